//! A round as shown: the one place a round's shown fields (its tau, rho, diversity and mean
//! music fit) are filled, for the page's sessions and the simulated users' alike.

use crate::search::{PhiSpread, Round, SearchSettings, Session};

/// Round `r` of a bar's search showing `candidates` (liked, rejected and every score in the
/// user's taste left empty: the caller fills what it knows).
pub fn shown_round(
    session: &Session<'_>,
    settings: &SearchSettings,
    r: usize,
    candidates: Vec<usize>,
    phi: PhiSpread,
) -> Round {
    let diversity = session.diversity(&candidates);
    let mean_rel = candidates.iter().map(|&c| session.rel()[c]).sum::<f64>() / candidates.len() as f64;
    Round {
        round: r,
        tau: settings.tau.at(r),
        rho: session.rho(),
        candidates,
        liked: vec![],
        rejected: vec![],
        diversity,
        mean_rel,
        best_target_d: None,
        target_found: None,
        hit: None,
        regret: None,
        regret_pct: None,
        phi,
    }
}
