//! One search session for one music part: rounds of n candidates chosen greedily by Eq. 1 with
//! the diversity/preference term of Eq. 3, refined by the user's likes and rejections.
//!
//! How a round works:
//! 1. The pool R is every segment not shown earlier in the session (exclusion configurable).
//! 2. rel'(m) = rel(q, m) before any feedback; afterwards
//!    `lambda rel(q, m) + (1 - lambda) cos01(query, f(m))`, the query moved by Rocchio. The
//!    query is a weighted sum of judged segments' feature vectors, kept as those weights:
//!    `<query, f(m)> = sum_s alpha_s K(s, m)` with the feedback kernel K
//!    ([`FeatureTables::feedback_kernel`]), so the feature vectors are never materialised.
//! 3. Greedy: `m_{n+1} = argmax rho rel'(m) + (1 - rho) Phi(m, S_n, L)`,
//!    `Phi = tau min_{S_n} D~ + (1 - tau) S~`. D~ is the min-D of each pool member to the picks
//!    so far, S~ max Sim over L (or the learned preference term); the min over an empty S_n and
//!    the max over an empty L are 0. Each term is put on [0, 1] over the pool (`search.terms`):
//!    by default (`"rank"`, METHOD 4) each by its rank (ties share their average rank): rel' and
//!    S~ over the round's pool, D~ at each greedy step over the members still to choose from, so
//!    that every term spreads alike and rho and tau weigh what they say; `"scaled"`, the earlier
//!    rule, leaves rel' as it is, divides D~ by its largest value over the pool and, with
//!    `normalize_sim`, stretches S~ by its pool minimum and maximum (measured: D~ then spans
//!    p10-p90 0.70-0.94 of the pool against S~'s 0.17-0.69, so tau did not weigh two terms on one
//!    scale). Ties go to the lower segment id.
//! 4. The user (a [`super::users::Decider`]) likes and rejects; L grows; the query moves.
//!
//! Each round also reports the spread over the pool (p10 and p90) of both terms of Phi as
//! they entered the choice ([`PhiSpread`]), so that one can see whether tau weighs two terms
//! on one scale.
//!
//! Why `normalize_sim` defaults to on under `terms = "scaled"` (measured by
//! `experiments/preference.toml` on the full salsa set, 432 segments, rounds 1-9): D~ spans p10-p90
//! = 0.70-0.94 of the pool, raw max Sim 0.23-0.55 and normalised max Sim 0.17-0.69, so normalising
//! gives the preference term the wider spread that its weight (1 - tau) promises. Paired with the
//! raw twin of each schedule (3 tau shapes x 3 rho x 3 users x 200 sessions, the report's `raw_sim`
//! comparisons), 12 of 54 hit@5 and regret@5 differences favour normalising with 95 % intervals
//! that exclude 0 and 1 favours raw; pooled over the 5,400 session pairs, hit@5 +0.019 [+0.011,
//! +0.026] and regret@5 -0.11 [-0.15, -0.07] z. A small gain, but one whose interval excludes 0.
//!
//! Baselines ([`Arm`]) use the same loop: `Random` shows uniformly random unseen segments,
//! `MusicFit` ranks by rel alone (rho = 1, feedback ignored), `NoFeedback` runs the schedule
//! with every like and rejection ignored.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bank::FeatureBank;
use super::learned::Learner;
use super::{SearchSettings, TermScale};
use crate::features::FeatureTables;
use crate::util::stats;

/// Which candidate rule a session follows: the paper's search, or a baseline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arm {
    /// Eq. 1 and 3 with relevance feedback.
    #[default]
    Search,
    /// Eq. 1 and 3 with every like and rejection ignored (L empty, no query).
    NoFeedback,
    /// n uniformly random segments not shown before.
    Random,
    /// The n best by music fit rel alone (rho = 1, no diversity, no feedback).
    MusicFit,
    /// n random unseen segments whose music fit matches the search's candidates of the same
    /// round: for each of the search's n, one drawn at random from the pool members nearest
    /// it by rank of rel ([`Session::propose_matching`]). Feedback and taste ignored.
    RandomMusic,
}

impl Arm {
    /// Its name in configs and tables.
    pub fn name(self) -> &'static str {
        match self {
            Arm::Search => "search",
            Arm::NoFeedback => "no_feedback",
            Arm::Random => "random",
            Arm::MusicFit => "music_fit",
            Arm::RandomMusic => "random_music",
        }
    }
    fn uses_feedback(self) -> bool {
        self == Arm::Search
    }
}

/// The spread over the pool of Phi's two terms in one round, as they entered the choice:
/// D~ averaged over the greedy steps after the first, S~ (max Sim over L, normalised when
/// `normalize_sim`). 0 where a term is absent (no pick yet, nothing liked).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhiSpread {
    pub div_p10: f64,
    pub div_p90: f64,
    pub sim_p10: f64,
    pub sim_p90: f64,
}

/// One round as shown and judged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Round {
    pub round: usize,
    pub tau: f64,
    pub rho: f64,
    /// Segment ids, in the order they were picked.
    pub candidates: Vec<usize>,
    pub liked: Vec<usize>,
    pub rejected: Vec<usize>,
    /// Mean pairwise D of the shown candidates (the paper's Fig. 4 measure).
    pub diversity: f64,
    /// Mean music fit rel(q, m) of the shown candidates.
    pub mean_rel: f64,
    /// Smallest D from anything shown so far to the target (if the user has one).
    pub best_target_d: Option<f64>,
    /// Whether the target (or a segment within the radius) has been shown by this round.
    pub target_found: Option<bool>,
    /// Whether something in the top 1 % of the database by the user's own utility has been
    /// shown by this round (users with a utility).
    pub hit: Option<bool>,
    /// The best utility in the database minus the best shown by this round, in the
    /// utility's z units (users with a utility).
    pub regret: Option<f64>,
    /// The share of the database, in percent, whose utility is above the best shown by this
    /// round (0: the best was shown; users with a utility).
    #[serde(default)]
    pub regret_pct: Option<f64>,
    /// Phi's two terms over the pool.
    pub phi: PhiSpread,
}

/// The search state for one music part.
pub struct Session<'a> {
    tables: &'a FeatureTables,
    settings: &'a SearchSettings,
    /// rel(q, m) for every segment (music fit only).
    rel: Vec<f64>,
    /// Segments that may ever be shown (all, unless restricted).
    allowed: Vec<bool>,
    shown: Vec<bool>,
    liked: Vec<usize>,
    rejected: Vec<usize>,
    /// The Rocchio query as weights over judged segments (`q = sum alpha_s f(s)`).
    query: BTreeMap<usize, f64>,
    /// K(s, .) over all segments, for every segment the query has touched.
    kernel_rows: BTreeMap<usize, Vec<f64>>,
    /// K(m, m) for every segment (filled once the query exists).
    self_kernel: Vec<f64>,
    round: usize,
    arm: Arm,
    /// Draws the random baseline's candidates.
    rng: ChaCha8Rng,
    /// The learned feedback ([`super::learned`]), when the settings ask for it: the bank, the
    /// music fit z-scored over the database, and the learner.
    learned: Option<(std::sync::Arc<FeatureBank>, Vec<f64>, Learner)>,
}

/// Half the window of the music-matched random draw, as a share of the pool.
pub const MATCH_WINDOW: f64 = 0.02;

/// p10 and p90 of values (0, 0 when empty), by selection.
fn p10_p90(v: &mut [f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len();
    let at = |v: &mut [f64], q: f64| {
        let k = ((n - 1) as f64 * q).round() as usize;
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    (at(v, 0.1), at(v, 0.9))
}

/// cos01(a, b) = (1 + cos(a, b)) / 2, in [0, 1]; 0.5 when either vector is zero.
pub fn cos01(a: &[f32], b: &[f32]) -> f64 {
    let dot = crate::util::dot_f32(a, b) as f64;
    let na = crate::util::dot_f32(a, a) as f64;
    let nb = crate::util::dot_f32(b, b) as f64;
    if na <= 1e-30 || nb <= 1e-30 { 0.5 } else { (0.5 * (1.0 + dot / (na.sqrt() * nb.sqrt()))).clamp(0.0, 1.0) }
}

impl<'a> Session<'a> {
    /// A session for the music part whose RMS percentile (among the song's bars) is
    /// `music_percentile`.
    pub fn new(tables: &'a FeatureTables, settings: &'a SearchSettings, music_percentile: f64) -> Session<'a> {
        let rel =
            tables.intensity_percentile.iter().map(|&p| crate::features::rel(music_percentile, p)).collect::<Vec<_>>();
        let n = rel.len();
        Session {
            tables,
            settings,
            rel,
            allowed: vec![true; n],
            shown: vec![false; n],
            liked: Vec::new(),
            rejected: Vec::new(),
            query: BTreeMap::new(),
            kernel_rows: BTreeMap::new(),
            self_kernel: Vec::new(),
            round: 0,
            arm: Arm::Search,
            rng: ChaCha8Rng::seed_from_u64(0),
            learned: None,
        }
    }

    /// Learns the user's taste over `bank` ([`super::learned`]) in place of Rocchio's query and
    /// Sim to the liked segments (what `search.feedback = "learned"` asks for).
    pub fn with_learner(mut self, bank: std::sync::Arc<FeatureBank>) -> Session<'a> {
        let rel_z = super::bank::zscore_all(&self.rel);
        self.learned = Some((bank, rel_z, Learner::new()));
        self
    }

    /// What the learner has learned so far, in plain words (empty without a learner or a
    /// choice): see [`Learner::explain`].
    pub fn learned_so_far(&self, top: usize) -> Vec<(String, f64)> {
        let pool: Vec<usize> = (0..self.rel.len()).filter(|&m| self.allowed[m]).collect();
        self.learner().map(|(b, r, l)| l.explain(b, r, &pool, top)).unwrap_or_default()
    }

    /// The learner, when this session learns.
    pub fn learner(&self) -> Option<(&FeatureBank, &[f64], &Learner)> {
        self.learned.as_ref().map(|(b, r, l)| (&**b, &r[..], l))
    }

    /// Follows a baseline's rule instead; `seed` drives the random baseline.
    pub fn with_arm(mut self, arm: Arm, seed: u64) -> Session<'a> {
        self.arm = arm;
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6E64_6F6D_0001);
        self
    }

    pub fn arm(&self) -> Arm {
        self.arm
    }

    /// rho in force this round (1 for the music-fit baseline).
    pub fn rho(&self) -> f64 {
        if self.arm == Arm::MusicFit { 1.0 } else { self.settings.rho.at(self.round) }
    }

    /// Restricts the segments that may be shown (for example to one skeleton).
    pub fn restrict(&mut self, allowed: &[bool]) {
        self.allowed = allowed.to_vec();
    }

    pub fn rel(&self) -> &[f64] {
        &self.rel
    }
    pub fn liked(&self) -> &[usize] {
        &self.liked
    }
    pub fn round(&self) -> usize {
        self.round
    }

    /// rel'(m): music fit blended with the feedback query once there is one (`qq` is the
    /// query's squared norm).
    fn rel_prime(&self, m: usize, qq: f64) -> f64 {
        if self.query.is_empty()
            || self.settings.rocchio.disabled
            || !self.arm.uses_feedback()
            || self.learned.is_some()
        {
            return self.rel[m];
        }
        let lambda = self.settings.feedback_lambda;
        let qf: f64 = self.query.iter().map(|(s, a)| a * self.kernel_rows[s][m]).sum();
        lambda * self.rel[m] + (1.0 - lambda) * crate::features::cos01_of(qf, qq, self.self_kernel[m])
    }

    /// rel'(m) as the next round would use it (the music fit blended with the query).
    pub fn rel_feedback(&self, m: usize) -> f64 {
        let qq = if self.query.is_empty() { 0.0 } else { self.query_norm2() };
        self.rel_prime(m, qq)
    }

    /// The Rocchio query as weights over the segments judged so far.
    pub fn query(&self) -> &BTreeMap<usize, f64> {
        &self.query
    }

    /// The query's squared norm, `sum_{s,t} alpha_s alpha_t K(s, t)`.
    fn query_norm2(&self) -> f64 {
        self.query
            .iter()
            .map(|(s, a)| self.query.iter().map(|(t, b)| a * b * self.kernel_rows[s][*t]).sum::<f64>())
            .sum()
    }

    /// Chooses the next round's candidates (does not record them as shown).
    pub fn propose(&mut self) -> Vec<usize> {
        self.propose_with_spread().0
    }

    /// The next round's candidates, and the spread of Phi's terms over the pool.
    pub fn propose_with_spread(&mut self) -> (Vec<usize>, PhiSpread) {
        let n = self.settings.candidates;
        let tau = self.settings.tau.at(self.round);
        let rho = self.rho();
        let pool: Vec<usize> = (0..self.rel.len())
            .filter(|&m| self.allowed[m] && !(self.settings.exclude_shown && self.shown[m]))
            .collect();
        if pool.is_empty() {
            return (Vec::new(), PhiSpread::default());
        }
        if self.arm == Arm::Random {
            let mut left = pool;
            let mut picks = Vec::with_capacity(n);
            while picks.len() < n && !left.is_empty() {
                let j = self.rng.random_range(0..left.len());
                picks.push(left.swap_remove(j));
            }
            return (picks, PhiSpread::default());
        }
        let measure = self.tables.measure();
        let measure = measure.as_ref();
        let mut spread = PhiSpread::default();
        // Per pool member: rel', the best Sim to a liked segment, and the running min D to picks.
        let qq = if self.query.is_empty() { 0.0 } else { self.query_norm2() };
        let rank = self.settings.terms == TermScale::Rank;
        let mut rel_p: Vec<f64> = pool.par_iter().map(|&m| self.rel_prime(m, qq)).collect();
        if rank {
            stats::rank_unit(&mut rel_p);
        }
        let liked: &[usize] = if self.arm.uses_feedback() { &self.liked } else { &[] };
        let learns = matches!(self.arm, Arm::Search | Arm::NoFeedback);
        if let Some((bank, rel_z, learner)) = self.learned.as_ref().filter(|_| learns) {
            // The learned preference term: the posterior's upper confidence bound (0 until a
            // choice is seen, so always for the no-feedback twin, which never observes), on
            // [0, 1] over the pool.
            let bound = if tau >= 1.0 {
                vec![0.0; pool.len()]
            } else {
                let mut b = learner.upper_bound(bank, rel_z, &pool);
                if rank {
                    stats::rank_unit(&mut b)
                } else {
                    stats::stretch_unit(&mut b)
                }
                b
            };
            if tau < 1.0 {
                (spread.sim_p10, spread.sim_p90) = p10_p90(&mut bound.clone());
            }
            return self.greedy(&pool, &rel_p, &bound, n, tau, rho, spread);
        }
        let mut like_sim: Vec<f64> = if liked.is_empty() || tau >= 1.0 {
            vec![0.0; pool.len()]
        } else {
            pool.par_iter().map(|&m| liked.iter().map(|&l| measure.sim(m, l)).fold(0.0, f64::max)).collect()
        };
        if !liked.is_empty() && tau < 1.0 {
            if rank {
                stats::rank_unit(&mut like_sim);
            } else if self.settings.normalize_sim {
                stats::stretch_unit(&mut like_sim);
            }
            (spread.sim_p10, spread.sim_p90) = p10_p90(&mut like_sim.clone());
        }
        self.greedy(&pool, &rel_p, &like_sim, n, tau, rho, spread)
    }

    /// Eq. 1 and 3, greedily: each pick maximises `rho rel' + (1 - rho) (tau D~ + (1 - tau)
    /// pref)`, `pref` the preference term of each pool member (S~, or the learned UCB).
    #[allow(clippy::too_many_arguments)]
    fn greedy(
        &self,
        pool: &[usize],
        rel_p: &[f64],
        like_sim: &[f64],
        n: usize,
        tau: f64,
        rho: f64,
        mut spread: PhiSpread,
    ) -> (Vec<usize>, PhiSpread) {
        let measure = self.tables.measure();
        let measure = measure.as_ref();
        let mut min_d = vec![f64::INFINITY; pool.len()];
        let mut taken = vec![false; pool.len()];
        let mut picks = Vec::with_capacity(n);
        let (mut div_p10, mut div_p90, mut div_steps) = (0.0, 0.0, 0usize);
        // D~ matters only when Phi does and tau gives it weight.
        let track_d = rho < 1.0 && tau > 0.0;
        let rank = self.settings.terms == TermScale::Rank;
        let mut div_tilde = vec![0.0; pool.len()];
        for step in 0..n.min(pool.len()) {
            // D~ of the members still to choose from: min-D to the picks, by its rank among
            // them or scaled by its largest value (`search.terms`).
            if step > 0 && track_d {
                let open: Vec<usize> = (0..pool.len()).filter(|&i| !taken[i]).collect();
                let mut d: Vec<f64> = open.iter().map(|&i| min_d[i]).collect();
                if rank {
                    stats::rank_unit(&mut d);
                } else {
                    let d_scale = d.iter().copied().fold(0.0, f64::max).max(1e-12);
                    d.iter_mut().for_each(|v| *v /= d_scale);
                }
                for (&i, &v) in open.iter().zip(&d) {
                    div_tilde[i] = v;
                }
                let (a, b) = p10_p90(&mut d);
                div_p10 += a;
                div_p90 += b;
                div_steps += 1;
            }
            let mut best: Option<(usize, f64)> = None;
            for i in 0..pool.len() {
                if taken[i] {
                    continue;
                }
                let diversity = if step == 0 || !track_d { 0.0 } else { div_tilde[i] };
                let phi = tau * diversity + (1.0 - tau) * like_sim[i];
                let score = rho * rel_p[i] + (1.0 - rho) * phi;
                // Strictly greater: pool is in ascending id order, so ties go to the lower id.
                if best.is_none_or(|(_, b)| score > b) {
                    best = Some((i, score));
                }
            }
            let Some((bi, _)) = best else { break };
            taken[bi] = true;
            let pick = pool[bi];
            picks.push(pick);
            if step + 1 < n && track_d {
                let updates: Vec<(usize, f64)> = pool
                    .par_iter()
                    .enumerate()
                    .filter(|(i, _)| !taken[*i])
                    .map(|(i, &m)| (i, measure.dist(m, pick)))
                    .collect();
                for (i, d) in updates {
                    if d < min_d[i] {
                        min_d[i] = d;
                    }
                }
            }
        }
        if div_steps > 0 {
            spread.div_p10 = div_p10 / div_steps as f64;
            spread.div_p90 = div_p90 / div_steps as f64;
        }
        (picks, spread)
    }

    /// The music-matched random draw: for each segment of `reference` (the search's
    /// candidates this round, in order), one segment drawn uniformly from the window of pool
    /// members nearest it by rank of rel (the window: `MATCH_WINDOW` of the pool on each side,
    /// at least 3 segments), each drawn once. The pool is this session's own (its unseen
    /// segments), so the draw ignores feedback and taste; only the music fit is matched.
    pub fn propose_matching(&mut self, reference: &[usize]) -> Vec<usize> {
        let mut pool: Vec<usize> = (0..self.rel.len())
            .filter(|&m| self.allowed[m] && !(self.settings.exclude_shown && self.shown[m]))
            .collect();
        // By rel, ties by id: a rank order to draw near.
        pool.sort_by(|&a, &b| self.rel[a].total_cmp(&self.rel[b]).then(a.cmp(&b)));
        let half = ((pool.len() as f64 * MATCH_WINDOW).round() as usize).max(3);
        let mut taken = vec![false; pool.len()];
        let mut picks = Vec::with_capacity(reference.len());
        for &r in reference {
            if picks.len() == pool.len() {
                break;
            }
            let target = self.rel[r];
            let at = pool.partition_point(|&m| self.rel[m] < target).min(pool.len() - 1);
            let (lo, hi) = (at.saturating_sub(half), (at + half).min(pool.len() - 1));
            let mut window: Vec<usize> = (lo..=hi).filter(|&i| !taken[i]).collect();
            // Widen until something is free (the pool can run short late in a session).
            let mut w = half;
            while window.is_empty() {
                w *= 2;
                let (lo, hi) = (at.saturating_sub(w), (at + w).min(pool.len() - 1));
                window = (lo..=hi).filter(|&i| !taken[i]).collect();
            }
            let i = window[self.rng.random_range(0..window.len())];
            taken[i] = true;
            picks.push(pool[i]);
        }
        picks
    }

    /// Whether a segment is left to propose once `candidates` are recorded as shown (what a
    /// proposal draws from: the allowed segments, the shown ones out where they are excluded).
    pub fn any_left_after(&self, candidates: &[usize]) -> bool {
        (0..self.rel.len())
            .any(|m| self.allowed[m] && !(self.settings.exclude_shown && (self.shown[m] || candidates.contains(&m))))
    }

    /// Records a shown round and the user's judgement; moves the query (Rocchio). Baselines
    /// record only what was shown.
    pub fn record(&mut self, candidates: &[usize], liked: &[usize], rejected: &[usize]) {
        for &c in candidates {
            self.shown[c] = true;
        }
        self.round += 1;
        if !self.arm.uses_feedback() {
            return;
        }
        for &l in liked {
            if !self.liked.contains(&l) {
                self.liked.push(l);
            }
        }
        let rejected: Vec<usize> = rejected.iter().copied().filter(|r| !liked.contains(r)).collect();
        self.rejected.extend(rejected.iter().copied());
        if let Some((bank, rel_z, learner)) = self.learned.as_mut() {
            learner.observe(candidates, liked, &rejected);
            learner.fit(bank, rel_z);
            return;
        }
        if self.settings.rocchio.disabled || (liked.is_empty() && rejected.is_empty()) {
            return;
        }
        let r = &self.settings.rocchio;
        for a in self.query.values_mut() {
            *a *= r.a;
        }
        let mut add = |set: &[usize], w: f64| {
            if set.is_empty() {
                return;
            }
            let w = w / set.len() as f64;
            for &s in set {
                *self.query.entry(s).or_insert(0.0) += w;
            }
        };
        add(liked, r.b);
        add(&rejected, -r.c);
        let tables = self.tables;
        let n = self.rel.len();
        let space = self.settings.feedback_space.unwrap_or(tables.settings.feedback_space);
        if self.self_kernel.is_empty() {
            self.self_kernel = (0..n).into_par_iter().map(|m| tables.feedback_kernel_in(space, m, m)).collect();
        }
        let missing: Vec<usize> = self.query.keys().copied().filter(|s| !self.kernel_rows.contains_key(s)).collect();
        for s in missing {
            let row: Vec<f64> = (0..n).into_par_iter().map(|m| tables.feedback_kernel_in(space, s, m)).collect();
            self.kernel_rows.insert(s, row);
        }
    }

    /// Mean pairwise D over a set of candidates (0 for fewer than two).
    pub fn diversity(&self, candidates: &[usize]) -> f64 {
        let measure = self.tables.measure();
        let mut s = 0.0;
        let mut k = 0usize;
        for i in 0..candidates.len() {
            for j in i + 1..candidates.len() {
                s += measure.dist(candidates[i], candidates[j]);
                k += 1;
            }
        }
        if k == 0 { 0.0 } else { s / k as f64 }
    }
}
