//! Candidate search with relevance feedback (paper section 1.1, Eq. 1 and 3; METHOD.md section 4).

pub mod schedule;
pub mod session;
pub mod taste;
pub mod taste_file;
pub mod users;

use serde::{Deserialize, Serialize};

pub use schedule::Schedule;
pub use session::{Arm, PhiSpread, Round, Session};
pub use taste::TasteTable;
pub use users::{Decider, DecisionRule, Policy, TargetSpace, TargetSpec, TasteUnit, UserContext, UserSpec};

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
    /// A shown segment within this D of the target counts as finding it (target seekers in
    /// the system's space). Default 0.15.
    pub target_radius_d: f64,
    /// Stretch max Sim over L onto [0, 1] over the pool (by its minimum and maximum), as D~
    /// is, so that tau weighs two terms on one scale. Default true (see
    /// [`session`] for the measurement behind it).
    pub normalize_sim: bool,
    /// The space the Rocchio query lives in for this search: `"eigen"` or `"kinetic"`.
    /// Default: `features.feedback_space`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_space: Option<crate::features::FeedbackSpace>,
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
            normalize_sim: true,
            feedback_space: None,
        }
    }
}

impl SearchSettings {
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if self.candidates == 0 {
            return Err("search.candidates must be at least 1".into());
        }
        if self.rounds == 0 {
            return Err("search.rounds must be at least 1 (a session shows at least one round)".into());
        }
        if !(0.0..=1.0).contains(&self.feedback_lambda) {
            return Err(format!("search.feedback_lambda must lie in [0, 1], got {}", self.feedback_lambda).into());
        }
        self.rho.validate("search.rho")?;
        self.tau.validate("search.tau")?;
        Ok(())
    }
}

/// What one session needs besides the database.
pub struct SessionInputs<'a> {
    pub settings: &'a SearchSettings,
    /// The part's RMS percentile among the song's bars.
    pub music_percentile: f64,
    pub user: &'a UserSpec,
    pub seed: u64,
    /// Segments that may be shown (None: all).
    pub allowed: Option<&'a [bool]>,
    pub arm: Arm,
    /// Segment properties, for users that need them ([`UserSpec::needs_taste_table`]);
    /// computed here when missing and needed.
    pub taste: Option<&'a TasteTable>,
    /// The bar searched (a replayed log is looked up by it).
    pub part: Option<usize>,
    /// The content hash of the song whose bar this is: a replayed log must come from a session
    /// on the same song (its bars, and so its candidates, are the song's). None: not checked.
    pub music_hash: Option<&'a str>,
    /// The seed of a taste drawn per seed (`draw = K`), shared by every track and part of a
    /// run's seed. None: the session's seed.
    pub taste_seed: Option<u64>,
}

/// Why a session cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// The user's spec is not allowed (named field).
    #[error(transparent)]
    User(#[from] crate::util::toml_file::InvalidSetting),
    #[error("user {user:?} needs the segment properties (no taste table was given)")]
    NeedsTaste { user: String },
    /// A hidden target that names nothing the session may show.
    #[error("{0}")]
    Target(String),
    /// A replayed session log that cannot be used.
    #[error("replay: {0}")]
    Replay(String),
    /// A utility table (`kind = "table"`) that cannot be used.
    #[error("{0}")]
    Table(String),
    /// The bodies the taste table reads.
    #[error(transparent)]
    Motion(#[from] crate::motion::MotionError),
}

/// Runs a whole session of the paper's search: `settings.rounds` rounds of propose, decide,
/// record. The same inputs and seed give the same rounds.
pub fn run_session(
    db: &crate::features::Database,
    settings: &SearchSettings,
    music_percentile: f64,
    user: &UserSpec,
    seed: u64,
    allowed: Option<&[bool]>,
) -> Result<Vec<Round>, SearchError> {
    Ok(run_arm(
        db,
        &SessionInputs {
            settings,
            music_percentile,
            user,
            seed,
            allowed,
            arm: Arm::Search,
            taste: None,
            part: None,
            music_hash: None,
            taste_seed: None,
        },
    )?
    .rounds)
}

/// What a session showed and what the user made of it.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionResult {
    pub rounds: Vec<Round>,
    /// The liked segment with the highest utility in the user's final taste (the first liked
    /// on ties); None for users without a utility or with no like.
    pub best_liked: Option<usize>,
}

/// Runs a whole session under any arm, scoring every round in the user's own utility.
pub fn run_arm(db: &crate::features::Database, inputs: &SessionInputs) -> Result<SessionResult, SearchError> {
    let settings = inputs.settings;
    let tables = db.features();
    let all = vec![true; db.segments.len()];
    let allowed = inputs.allowed.unwrap_or(&all);
    let computed;
    let taste = match inputs.taste {
        Some(t) => Some(t),
        None if inputs.user.needs_taste_table() => {
            let map = db.joint_map.clone().unwrap_or_default();
            computed = TasteTable::compute(db, &map)?;
            Some(&computed)
        }
        None => None,
    };
    let mut session = Session::new(tables, settings, inputs.music_percentile).with_arm(inputs.arm, inputs.seed);
    session.restrict(allowed);
    let rel: Vec<f64> = session.rel().to_vec();
    let cx = UserContext { taste, seed: inputs.seed, taste_seed: inputs.taste_seed, allowed, music_rel: Some(&rel) };
    let mut decider = Decider::in_context(inputs.user, db, &cx)?.with_part(inputs.part).on_song(inputs.music_hash)?;
    // The music-matched random baseline shows random segments whose music fit matches what
    // the search shows: the search runs beside it, with a user of its own who judges the
    // search's candidates exactly as in the search's own run.
    let mut shadow = match inputs.arm {
        Arm::RandomMusic => {
            let mut s = Session::new(tables, settings, inputs.music_percentile);
            s.restrict(allowed);
            let d = Decider::in_context(inputs.user, db, &cx)?.with_part(inputs.part).on_song(inputs.music_hash)?;
            Some((s, d))
        }
        _ => None,
    };
    let mut rounds = Vec::with_capacity(settings.rounds);
    let mut shown: Vec<usize> = Vec::new();
    let mut found = false;
    let mut last_taste: Option<usize> = None;
    for r in 0..settings.rounds {
        let (candidates, phi) = match shadow.as_mut() {
            Some((search, searcher)) => {
                let (shown, phi) = search.propose_with_spread();
                let (l, j) = searcher.decide(r, &shown);
                search.record(&shown, &l, &j);
                (session.propose_matching(&shown), phi)
            }
            None => session.propose_with_spread(),
        };
        if candidates.is_empty() {
            break;
        }
        let (liked, rejected) = decider.decide(r, &candidates);
        let diversity = session.diversity(&candidates);
        let mean_rel = candidates.iter().map(|&c| session.rel()[c]).sum::<f64>() / candidates.len() as f64;
        shown.extend(candidates.iter().copied());
        // Scored in the user's own taste in force this round, over everything shown so far.
        let taste_now = decider.taste_at(r);
        let best_shown = taste_now.map(|t| shown.iter().map(|&c| t.z[c]).fold(f64::NEG_INFINITY, f64::max));
        let hit = taste_now.zip(best_shown).map(|(t, b)| b >= t.top_threshold);
        let regret = taste_now.zip(best_shown).map(|(t, b)| (t.best - b).max(0.0));
        let regret_pct = taste_now.zip(best_shown).map(|(t, b)| 100.0 * t.share_above(b));
        let (best, target_found) = match taste_now.and_then(|x| x.target.as_ref().map(|t| (x, t))) {
            Some((x, t)) => {
                // A new target (a change of taste) starts its own record.
                if last_taste != Some(x.from_round) {
                    last_taste = Some(x.from_round);
                    found = false;
                }
                // The seeker's raw utility is minus its distance to the target.
                let d = -shown.iter().map(|&c| x.raw[c]).fold(f64::NEG_INFINITY, f64::max);
                let now = match t.space {
                    TargetSpace::System => {
                        shown.iter().any(|c| t.segments.contains(c)) || d <= settings.target_radius_d
                    }
                    _ => hit == Some(true),
                };
                found |= now;
                (Some(d), Some(found))
            }
            None => (None, None),
        };
        rounds.push(Round {
            round: r,
            tau: settings.tau.at(r),
            rho: session.rho(),
            candidates: candidates.clone(),
            liked: liked.clone(),
            rejected: rejected.clone(),
            diversity,
            mean_rel,
            best_target_d: best,
            target_found,
            hit,
            regret,
            regret_pct,
            phi,
        });
        session.record(&candidates, &liked, &rejected);
    }
    let best_liked = decider.taste_at(rounds.len().saturating_sub(1)).and_then(|t| {
        let mut best: Option<(usize, f64)> = None;
        for l in rounds.iter().flat_map(|r| r.liked.iter().copied()) {
            if best.is_none_or(|(_, b)| t.z[l] > b) {
                best = Some((l, t.z[l]));
            }
        }
        best.map(|(l, _)| l)
    });
    Ok(SessionResult { rounds, best_liked })
}
