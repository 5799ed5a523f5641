//! One search session for one music part: rounds of n candidates chosen greedily by Eq. 1 with
//! the diversity/preference term of Eq. 3, refined by the user's likes and rejections.
//!
//! How a round works:
//! 1. The pool R is every segment not shown earlier in the session (exclusion configurable).
//! 2. rel'(m) = rel(q, m) before any feedback; afterwards
//!    `lambda rel(q, m) + (1 - lambda) cos01(query, f(m))`, the query moved by Rocchio.
//! 3. Greedy: `m_{n+1} = argmax rho rel'(m) + (1 - rho) Phi(m, S_n, L)`,
//!    `Phi = tau min_{S_n} D~ + (1 - tau) max_L Sim`. D~ is the min-D of each pool member to
//!    the picks so far, divided by its largest value over the pool (so the most distant member
//!    gets 1); the min over an empty S_n and the max over an empty L are 0. Ties go to the
//!    lower segment id.
//! 4. The user (a [`super::users::Decider`]) likes and rejects; L grows; the query moves.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::SearchSettings;
use crate::features::FeatureTables;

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
    /// The Rocchio query (f32, like the feedback vectors it is compared with).
    query: Option<Vec<f32>>,
    round: usize,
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
        let rel = tables.intensity_percentile.iter().map(|&p| crate::features::rel(music_percentile, p)).collect::<Vec<_>>();
        let n = rel.len();
        Session { tables, settings, rel, allowed: vec![true; n], shown: vec![false; n], liked: Vec::new(), rejected: Vec::new(), query: None, round: 0 }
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
        match &self.query {
            Some(q) if !self.settings.rocchio.disabled => {
                let lambda = self.settings.feedback_lambda;
                let f = self.tables.feedback_vector(m);
                let dot = crate::util::dot_f32(q, f) as f64;
                let ff = crate::util::dot_f32(f, f) as f64;
                let c = if qq <= 1e-30 || ff <= 1e-30 { 0.5 } else { (0.5 * (1.0 + dot / (qq.sqrt() * ff.sqrt()))).clamp(0.0, 1.0) };
                lambda * self.rel[m] + (1.0 - lambda) * c
            }
            _ => self.rel[m],
        }
    }

    /// Chooses the next round's candidates (does not record them as shown).
    pub fn propose(&self) -> Vec<usize> {
        let n = self.settings.candidates;
        let tau = self.settings.tau.at(self.round);
        let rho = self.settings.rho.at(self.round);
        let measure = self.tables.measure();
        let measure = measure.as_ref();
        let pool: Vec<usize> = (0..self.rel.len()).filter(|&m| self.allowed[m] && !(self.settings.exclude_shown && self.shown[m])).collect();
        if pool.is_empty() {
            return Vec::new();
        }
        // Per pool member: rel', the best Sim to a liked segment, and the running min D to picks.
        let qq = self.query.as_ref().map(|q| crate::util::dot_f32(q, q) as f64).unwrap_or(0.0);
        let rel_p: Vec<f64> = pool.par_iter().map(|&m| self.rel_prime(m, qq)).collect();
        let like_sim: Vec<f64> = if self.liked.is_empty() || tau >= 1.0 {
            vec![0.0; pool.len()]
        } else {
            pool.par_iter().map(|&m| self.liked.iter().map(|&l| measure.sim(m, l)).fold(0.0, f64::max)).collect()
        };
        let mut min_d = vec![f64::INFINITY; pool.len()];
        let mut taken = vec![false; pool.len()];
        let mut picks = Vec::with_capacity(n);
        for step in 0..n.min(pool.len()) {
            // D~: min-D to the picks, scaled by its largest value over the pool.
            let d_scale = if step == 0 {
                1.0
            } else {
                min_d.iter().zip(&taken).filter(|(_, t)| !**t).map(|(d, _)| *d).fold(0.0, f64::max).max(1e-12)
            };
            let mut best: Option<(usize, f64)> = None;
            for (i, &m) in pool.iter().enumerate() {
                if taken[i] {
                    continue;
                }
                let diversity = if step == 0 { 0.0 } else { min_d[i] / d_scale };
                let phi = tau * diversity + (1.0 - tau) * like_sim[i];
                let score = rho * rel_p[i] + (1.0 - rho) * phi;
                // Strictly greater: pool is in ascending id order, so ties go to the lower id.
                if best.is_none_or(|(_, b)| score > b) {
                    best = Some((i, score));
                }
                let _ = m;
            }
            let Some((bi, _)) = best else { break };
            taken[bi] = true;
            let pick = pool[bi];
            picks.push(pick);
            if step + 1 < n {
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
        picks
    }

    /// Records a shown round and the user's judgement; moves the query (Rocchio).
    pub fn record(&mut self, candidates: &[usize], liked: &[usize], rejected: &[usize]) {
        for &c in candidates {
            self.shown[c] = true;
        }
        for &l in liked {
            if !self.liked.contains(&l) {
                self.liked.push(l);
            }
        }
        self.rejected.extend(rejected.iter().copied().filter(|r| !liked.contains(r)));
        if !self.settings.rocchio.disabled && (!liked.is_empty() || !rejected.is_empty()) {
            let dim = self.tables.feedback_dim;
            let r = &self.settings.rocchio;
            let mut q: Vec<f64> = self.query.take().map(|q| q.iter().map(|&v| v as f64).collect()).unwrap_or_else(|| vec![0.0; dim]);
            for v in q.iter_mut() {
                *v *= r.a;
            }
            let mut add = |set: &[usize], w: f64| {
                if set.is_empty() {
                    return;
                }
                let w = w / set.len() as f64;
                for &s in set {
                    for (qv, &f) in q.iter_mut().zip(self.tables.feedback_vector(s)) {
                        *qv += w * f as f64;
                    }
                }
            };
            add(liked, r.b);
            add(rejected, -r.c);
            self.query = Some(q.iter().map(|&v| v as f32).collect());
        }
        self.round += 1;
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
