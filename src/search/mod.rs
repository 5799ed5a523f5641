//! Candidate search with relevance feedback (paper section 1.1, Eq. 1 and 3; METHOD.md section 4).

pub mod schedule;
pub mod session;
pub mod users;

use serde::{Deserialize, Serialize};

pub use schedule::Schedule;
pub use session::{Round, Session};
pub use users::{Decider, Policy, UserSpec};

use crate::motion::MotionDatabase;

/// Rocchio weights: `q' = a q + b mean(liked) - c mean(rejected)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RocchioSettings {
    /// Weight of the previous query. Default 1.0.
    pub a: f64,
    /// Weight of the liked centroid. Default 0.75.
    pub b: f64,
    /// Weight of the rejected centroid. Default 0.15.
    pub c: f64,
    /// Turn feedback off (the query never moves; rel stays the music fit alone). Default false.
    pub disabled: bool,
}

impl Default for RocchioSettings {
    fn default() -> Self {
        Self { a: 1.0, b: 0.75, c: 0.15, disabled: false }
    }
}

/// Settings of a search session (`[search]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchSettings {
    /// Candidates shown per round (n). Default 6.
    pub candidates: usize,
    /// Feedback rounds of a session. Default 8.
    pub rounds: usize,
    /// rho of Eq. 1 (relevance against diversity/preference), by round. Default constant 0.5.
    pub rho: Schedule,
    /// tau of Eq. 3 (diversity against preference), by round. Default exponential from 0.9,
    /// gamma 0.7, floor 0.05: it falls as the rounds go on, as in the paper.
    pub tau: Schedule,
    /// Leave out candidates shown in earlier rounds of the session. Default true.
    pub exclude_shown: bool,
    /// Once feedback exists, `rel' = lambda rel + (1 - lambda) cos01(query, f(m))`. Default 0.5.
    pub feedback_lambda: f64,
    pub rocchio: RocchioSettings,
    /// A shown segment within this D of the target counts as finding it. Default 0.15.
    pub target_radius_d: f64,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            candidates: 6,
            rounds: 8,
            rho: Schedule::Constant { value: 0.5 },
            tau: Schedule::Exponential { start: 0.9, gamma: 0.7, min: 0.05 },
            exclude_shown: true,
            feedback_lambda: 0.5,
            rocchio: RocchioSettings::default(),
            target_radius_d: 0.15,
        }
    }
}

impl SearchSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.candidates == 0 {
            return Err("search.candidates must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.feedback_lambda) {
            return Err(format!("search.feedback_lambda must lie in [0, 1], got {}", self.feedback_lambda));
        }
        self.rho.validate("search.rho")?;
        self.tau.validate("search.tau")?;
        Ok(())
    }
}

/// Runs a whole session: `settings.rounds` rounds of propose, decide, record.
///
/// `music_percentile` is the part's RMS percentile among the song's bars. `allowed`, if given,
/// restricts which segments may be shown. The same inputs and seed give the same rounds.
pub fn run_session(db: &MotionDatabase, settings: &SearchSettings, music_percentile: f64, policy: &Policy, seed: u64, allowed: Option<&[bool]>) -> Result<Vec<Round>, String> {
    let tables = db.features();
    let all = vec![true; db.segments.len()];
    let allowed = allowed.unwrap_or(&all);
    let mut session = Session::new(tables, settings, music_percentile);
    session.restrict(allowed);
    let mut decider = Decider::new(policy, db, seed, allowed)?;
    let mut rounds = Vec::with_capacity(settings.rounds);
    let mut best_target_d: Option<f64> = None;
    let mut found = false;
    for r in 0..settings.rounds {
        let candidates = session.propose();
        if candidates.is_empty() {
            break;
        }
        let (liked, rejected) = decider.decide(r, &candidates, db);
        let diversity = session.diversity(&candidates);
        let mean_rel = candidates.iter().map(|&c| session.rel()[c]).sum::<f64>() / candidates.len() as f64;
        let (best, target_found) = match &decider.target {
            Some(t) => {
                let d = candidates.iter().map(|&c| t.distance(tables, c)).fold(f64::INFINITY, f64::min);
                let hit = candidates.iter().any(|c| t.segments.contains(c)) || d <= settings.target_radius_d;
                found |= hit;
                best_target_d = Some(best_target_d.map_or(d, |b: f64| b.min(d)));
                (best_target_d, Some(found))
            }
            None => (None, None),
        };
        rounds.push(Round {
            round: r,
            tau: settings.tau.at(r),
            rho: settings.rho.at(r),
            candidates: candidates.clone(),
            liked: liked.clone(),
            rejected: rejected.clone(),
            diversity,
            mean_rel,
            best_target_d: best,
            target_found,
        });
        session.record(&candidates, &liked, &rejected);
    }
    Ok(rounds)
}
