//! A simulated user's session on one bar: the paper's loop of propose, decide and record for
//! `search.rounds` rounds, under any arm (the search, or a baseline), every round scored in the
//! user's own taste. What the experiment's runs and `choreo search` drive: the user steps a
//! [`BarSearch`], the bar's search that a page's session steps with a person's verdicts.

use crate::search::{
    Arm, Decider, FeedbackKind, Policy, Round, SearchError, SearchSettings, Session, TargetSpace, TasteTable,
    UserContext, UserSpec,
};

use super::bar::{BarSearch, Exhausted, Proposal};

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
    // The learned feedback's bank (built once per process and database).
    let bank = match settings.feedback {
        FeedbackKind::Learned => Some(crate::search::bank::bank_for(db, allowed)?),
        FeedbackKind::Rocchio => None,
    };
    let mut session =
        learning(&bank, Session::new(tables, settings, inputs.music_percentile).with_arm(inputs.arm, inputs.seed));
    session.restrict(allowed);
    let rel: Vec<f64> = session.rel().to_vec();
    let replay = match &inputs.user.policy {
        Policy::Replay { log } => Some(super::replay::rounds_of(log)?),
        _ => None,
    };
    let cx = UserContext {
        taste,
        seed: inputs.seed,
        taste_seed: inputs.taste_seed,
        allowed,
        music_rel: Some(&rel),
        replay: replay.as_ref(),
    };
    let mut decider = Decider::in_context(inputs.user, db, &cx)?.with_part(inputs.part).on_song(inputs.music_hash)?;
    // The music-matched random baseline shows random segments whose music fit matches what
    // the search shows: the search runs beside it, with a user of its own who judges the
    // search's candidates exactly as in the search's own run.
    let mut shadow = match inputs.arm {
        Arm::RandomMusic => {
            // The search's own arm and seed: its learner draws as in the search's own run.
            let mut s = learning(
                &bank,
                Session::new(tables, settings, inputs.music_percentile).with_arm(Arm::Search, inputs.seed),
            );
            s.restrict(allowed);
            let d = Decider::in_context(inputs.user, db, &cx)?.with_part(inputs.part).on_song(inputs.music_hash)?;
            match BarSearch::start(s, settings, Proposal::Own) {
                Ok(search) => Some((search, d)),
                Err(Exhausted) => return Ok(SessionResult { rounds: vec![], best_liked: None }),
            }
        }
        _ => None,
    };
    if settings.rounds == 0 {
        return Ok(SessionResult { rounds: vec![], best_liked: None });
    }
    // The shadow's user judges each of its rounds as it is shown.
    let mut judged = shadow.as_mut().map(|(search, searcher)| searcher.decide(0, &search.open.candidates));
    let mut bar = match BarSearch::start(session, settings, next_from(&shadow)) {
        Ok(bar) => bar,
        Err(Exhausted) => return Ok(SessionResult { rounds: vec![], best_liked: None }),
    };
    let mut shown: Vec<usize> = Vec::new();
    let mut found = false;
    let mut last_taste: Option<usize> = None;
    let mut r = 0;
    let rounds = loop {
        let candidates = bar.open.candidates.clone();
        let (liked, rejected) = decider.decide(r, &candidates);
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
        let round = &mut bar.open;
        (round.best_target_d, round.target_found) = (best, target_found);
        (round.hit, round.regret, round.regret_pct) = (hit, regret, regret_pct);
        r += 1;
        if r == settings.rounds {
            break bar.finish(liked, rejected);
        }
        // The shadow search closes its round with its user's verdicts and shows the next, which
        // this session's next round matches.
        if let Some((search, searcher)) = shadow.as_mut() {
            let (l, j) = judged.take().unwrap_or_default();
            if search.close(settings, l, j, Proposal::Own).is_err() {
                break bar.finish(liked, rejected);
            }
            judged = Some(searcher.decide(r, &search.open.candidates));
        }
        if bar.close(settings, liked.clone(), rejected.clone(), next_from(&shadow)).is_err() {
            break bar.finish(liked, rejected);
        }
    };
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

/// Where a session's next round comes from: its own proposal, or (the music-matched
/// baseline) a match of the shadow search's round on screen.
fn next_from<'r, D>(shadow: &'r Option<(BarSearch<'_>, D)>) -> Proposal<'r> {
    match shadow {
        Some((search, _)) => Proposal::Matching(&search.open),
        None => Proposal::Own,
    }
}

/// The session learning over `bank` when there is one ([`crate::search::learned`]).
fn learning<'t>(bank: &Option<std::sync::Arc<crate::search::bank::FeatureBank>>, s: Session<'t>) -> Session<'t> {
    match bank {
        Some(b) => s.with_learner(b.clone()),
        None => s,
    }
}
