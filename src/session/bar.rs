//! The search on one bar, stepped: the paper's loop of show, judge and close a round. A page's
//! session ([`super::Authoring`]) holds one per opened bar and steps it with its verdicts; a
//! simulated user ([`super::simulate`]) steps one with its decider's. Both show, judge and close
//! a round here and nowhere else.

use std::collections::BTreeMap;

use crate::ids::SegmentId;
use crate::search::{PhiSpread, Round, SearchSettings, Session};

use super::log::Verdict;

/// Where a bar's next round comes from.
#[derive(Clone, Copy, Debug)]
pub enum Proposal<'r> {
    /// The session's own proposal: the paper's search (Eq. 1-3), or its arm's baseline.
    Own,
    /// The music-matched random baseline: random segments whose music fit matches the
    /// candidates of another search's round (shown with that round's spread of Phi).
    Matching(&'r Round),
}

/// Nothing is left to show: every segment allowed has been shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Exhausted;

/// The search on one bar: the rounds closed so far and the open one.
pub struct BarSearch<'t> {
    session: Session<'t>,
    pub closed: Vec<Round>,
    /// The round on screen (liked and rejected empty: its verdicts are below, or the caller's).
    pub open: Round,
    /// A person's verdicts on the open round's candidates, by segment ([`Self::judge`]).
    pub verdicts: BTreeMap<SegmentId, Verdict>,
}

impl<'t> BarSearch<'t> {
    /// The bar's search with round 0 shown.
    pub fn start(
        mut session: Session<'t>,
        settings: &SearchSettings,
        from: Proposal,
    ) -> Result<BarSearch<'t>, Exhausted> {
        let open = propose(&mut session, settings, from)?;
        Ok(BarSearch { session, closed: Vec::new(), open, verdicts: BTreeMap::new() })
    }

    /// What the learned feedback has learned on this bar so far, in plain words with the
    /// correlation of each (empty for Rocchio or before any choice).
    pub fn learned_so_far(&self) -> Vec<(String, f64)> {
        self.session.learned_so_far(3)
    }

    /// A person's like, reject or cleared verdict on a candidate of the open round; false (and
    /// nothing changed) when the segment is not one of its candidates.
    pub fn judge(&mut self, segment: SegmentId, verdict: Verdict) -> bool {
        if !self.open.candidates.contains(&segment.index()) {
            return false;
        }
        match verdict {
            Verdict::None => self.verdicts.remove(&segment),
            v => self.verdicts.insert(segment, v),
        };
        true
    }

    /// The open round's candidates with the given verdict, in the round's order.
    pub fn with_verdict(&self, verdict: Verdict) -> Vec<usize> {
        self.open.candidates.iter().copied().filter(|&c| self.verdicts.get(&SegmentId(c)) == Some(&verdict)).collect()
    }

    /// Closes the open round with `liked` and `rejected` (relevance feedback) and shows the
    /// next from `next`; returns the closed round. Nothing changes when nothing would be left
    /// to show ([`Exhausted`]).
    pub fn close(
        &mut self,
        settings: &SearchSettings,
        liked: Vec<usize>,
        rejected: Vec<usize>,
        next: Proposal,
    ) -> Result<&Round, Exhausted> {
        let reference_empty = matches!(next, Proposal::Matching(r) if r.candidates.is_empty());
        if reference_empty || !self.session.any_left_after(&self.open.candidates) {
            return Err(Exhausted);
        }
        let mut closed = self.open.clone();
        (closed.liked, closed.rejected) = (liked, rejected);
        self.session.record(&closed.candidates, &closed.liked, &closed.rejected);
        // A segment is left to propose (checked above), so the proposal shows something.
        let next = propose(&mut self.session, settings, next)?;
        self.closed.push(closed);
        self.open = next;
        self.verdicts.clear();
        self.closed.last().ok_or(Exhausted)
    }

    /// Closes the open round as the last of the search: recorded with `liked` and `rejected`,
    /// nothing shown after it. Returns every round.
    pub fn finish(mut self, liked: Vec<usize>, rejected: Vec<usize>) -> Vec<Round> {
        let mut closed = self.open;
        (closed.liked, closed.rejected) = (liked, rejected);
        self.session.record(&closed.candidates, &closed.liked, &closed.rejected);
        self.closed.push(closed);
        self.closed
    }
}

/// Proposes a bar's next round and fills its shown fields ([`shown_round`]).
fn propose(session: &mut Session<'_>, settings: &SearchSettings, from: Proposal) -> Result<Round, Exhausted> {
    let r = session.round();
    let (candidates, phi) = match from {
        Proposal::Own => session.propose_with_spread(),
        Proposal::Matching(of) => (session.propose_matching(&of.candidates), of.phi),
    };
    if candidates.is_empty() {
        return Err(Exhausted);
    }
    Ok(shown_round(session, settings, r, candidates, phi))
}

/// A round as shown: the one place a round's shown fields (its tau, rho, diversity and mean
/// music fit) are filled.
///
/// Round `r` of a bar's search showing `candidates` (liked, rejected and every score in the
/// user's taste left empty: the caller fills what it knows).
fn shown_round(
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
