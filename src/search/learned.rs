//! A search that learns what the user likes from the likes and rejections themselves: a
//! Bayesian preference model over the feature bank ([`super::bank`]), after Chu and
//! Ghahramani (2005) and Brochu, de Freitas and Ghosh (2007), with candidates by an upper
//! confidence bound on the posterior.
//!
//! How it works:
//!
//! 1. **Choices.** Each closed round is a set of choices among its candidates: a liked
//!    candidate is preferred to each rejected one (weight 1), and, more weakly, to each one left
//!    unmarked (weight 1/2); an unmarked one is preferred to each rejected one (weight 1/2). A
//!    round with neither likes nor rejections says nothing.
//! 2. **Likelihood.** Bradley-Terry: `P(a preferred to b) = sigmoid(f(a) - f(b))`; the
//!    log-likelihood is the weighted sum over the choices.
//! 3. **The taste**, a Gaussian process with a sum kernel, written in weight space:
//!    `f(x) = sum_j a_j x_j + sum_c b_c psi_c + sum_c g_c phi_c`. `x` are a segment's
//!    coordinates (its bank scores, each scaled to unit variance over the database, and the
//!    bar's music fit, z-scored); `psi` its coordinates in the bank's local block, whose dot
//!    product is a squared-exponential kernel over the bank's scaled scores; `phi` its
//!    coordinates in the bank's system block, whose dot product is the system's own feedback
//!    kernel. The linear terms let a taste want the most of something; the local ones let it
//!    have its best anywhere, inside the database too (arms at shoulder height, footwork
//!    neither slow nor fast); the system ones let it be a closeness in the system's
//!    similarity. The local and system parts are stationary: their prior variance is the same
//!    at every segment, so their uncertainty lies wherever the choices have not reached, not
//!    at the edges of the database.
//! 4. **Prior, by empirical Bayes.** `a_j ~ N(0, s^2 / p)` (`p` coordinates),
//!    `b_c ~ N(0, q s^2)`, `g_c ~ N(0, t s^2)`, with the scale `s` in {1/2, 1, 2, 4}, the
//!    local share `q` in {0, 1, 4} and the system share `t` in {0, 1, 4} chosen each round by
//!    the Laplace approximation of the evidence: the data set the prior, not a constant, and a
//!    taste is free to switch a part off. The linear share is 1 in every prior: letting the
//!    evidence switch it off too was measured worse on the development run (README).
//! 5. **Posterior.** Laplace: the mode `f^` of the latent at the judged segments by Newton's
//!    method, the Hessian `W` of the negative log-likelihood there; in weight space the mean
//!    `Lambda Phi' K^-1 f^` and covariance `(Lambda^-1 + Phi' W Phi)^-1` (81 dimensions on
//!    the salsa set: exact).
//! 6. **Candidates.** Each round's preference term is the upper confidence bound
//!    `mean + KAPPA sd` of the posterior taste at each pool member, stretched onto [0, 1] over
//!    the pool; it takes the place of the paper's preference term `S~` in Eq. 3:
//!    `Phi = tau D~ + (1 - tau) f~`, and Eq. 1 is unchanged (rho still weighs the music fit,
//!    tau still trades variety). The bound explores where the posterior is unsure and exploits
//!    where it is sure; `KAPPA` is one sd, fixed in advance. Deterministic: no draws.
//!
//! Before any choice the term is 0: the first round shows music fit and variety alone (as
//! Rocchio's does before its first like), and the learned arm's `no_feedback` twin (its likes
//! ignored) shows what the search does without learning, round after round.
//!
//! Designs measured and replaced (README): Thompson sampling with one draw a round, and the
//! posterior probability of being among a draw's best 6 over 32 draws (both explored too far
//! for a 5-round session: a drawn taste's best is often at the database's edge); and centred
//! squares of the coordinates in place of the local block (a quadratic's prior variance grows
//! with the fourth power of a coordinate, so the bound's exploration went to the edges).

use nalgebra::{DMatrix, DVector};

use super::bank::FeatureBank;
use crate::util::stats::pearson;

/// Choices' weights: liked over rejected, liked over unmarked, unmarked over rejected.
pub const WEIGHT_STRONG: f64 = 1.0;
pub const WEIGHT_WEAK: f64 = 0.5;
/// Prior scales, linear, local and system shares the evidence chooses among.
pub const SCALES: [f64; 4] = [0.5, 1.0, 2.0, 4.0];
pub const LINEAR: [f64; 1] = [1.0];
pub const LOCAL: [f64; 3] = [0.0, 1.0, 4.0];
pub const SYSTEM: [f64; 3] = [0.0, 1.0, 4.0];
/// The upper confidence bound's width in posterior sds: one, fixed in advance (the 84 %
/// quantile of the taste at a segment), not fitted to any user.
pub const KAPPA: f64 = 1.0;

/// A weighted choice between two judged segments (indices into [`Learner`]'s items).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Choice {
    winner: usize,
    loser: usize,
    weight: f64,
}

/// The posterior in weight space under the prior the evidence chose.
#[derive(Clone, Debug)]
struct Fit {
    mean: DVector<f64>,
    /// Lower Cholesky factor of the weights' covariance.
    cov_l: DMatrix<f64>,
}

/// The learner of one search session.
#[derive(Clone, Debug, Default)]
pub struct Learner {
    /// The judged segments that enter a choice, in order of first appearance.
    items: Vec<usize>,
    choices: Vec<Choice>,
    fit: Option<Fit>,
    /// A prior fixed in advance instead of the evidence's choice.
    fixed_prior: Option<Prior>,
}

/// The coordinates the taste is a function of: the bank's scores scaled to unit variance and
/// the bar's music fit.
pub fn coordinates(bank: &FeatureBank, rel_z: &[f64], m: usize, out: &mut Vec<f64>) {
    out.clear();
    out.extend(bank.row(m).iter().zip(&bank.sd).map(|(x, s)| if *s > 1e-12 { x / s } else { 0.0 }));
    out.push(rel_z[m]);
}

/// The taste's features of a segment: its coordinates, its coordinates in the bank's local
/// block and its coordinates in the bank's system block.
pub fn features(bank: &FeatureBank, rel_z: &[f64], m: usize, out: &mut Vec<f64>) {
    coordinates(bank, rel_z, m, out);
    out.extend_from_slice(bank.local_row(m));
    out.extend_from_slice(bank.system_row(m));
}

/// A prior on the taste's weights: its scale `s` and the shares of the linear, local and
/// system parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    pub scale: f64,
    pub linear: f64,
    pub local: f64,
    pub system: f64,
}

impl Prior {
    /// Every prior the evidence chooses among, simplest first (ties go to the first).
    pub fn grid() -> Vec<Prior> {
        let mut grid = Vec::new();
        for &scale in &SCALES {
            for &linear in &LINEAR {
                for &local in &LOCAL {
                    for &system in &SYSTEM {
                        grid.push(Prior { scale, linear, local, system });
                    }
                }
            }
        }
        grid
    }

    /// The prior variances of the weights over `p` coordinates, `l` local and `r` system
    /// coordinates: `linear s^2 / p` each linear one, `local s^2` each local one and
    /// `system s^2` each system one (the local and system coordinates' squares sum to at most
    /// about 1 for every segment, their kernels' own value: those parts' variance is at most
    /// about `local s^2` and `system s^2`, and much the same everywhere).
    pub fn variances(&self, p: usize, l: usize, r: usize) -> Vec<f64> {
        let v = self.scale * self.scale;
        (0..p + l + r)
            .map(|j| {
                if j < p {
                    self.linear * v / p as f64
                } else if j < p + l {
                    self.local * v
                } else {
                    self.system * v
                }
            })
            .collect()
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `ln sigmoid(x)`, stable for large |x|.
fn ln_sigmoid(x: f64) -> f64 {
    if x >= 0.0 { -(-x).exp().ln_1p() } else { x - x.exp().ln_1p() }
}

impl Learner {
    /// A learner that has seen no choice.
    pub fn new() -> Learner {
        Learner { items: Vec::new(), choices: Vec::new(), fit: None, fixed_prior: None }
    }

    /// The same learner with its prior fixed (no empirical Bayes): what a check of the
    /// posterior's calibration under a known prior needs.
    pub fn with_fixed_prior(mut self, prior: Prior) -> Learner {
        self.fixed_prior = Some(prior);
        self
    }

    fn item(&mut self, m: usize) -> usize {
        match self.items.iter().position(|&i| i == m) {
            Some(i) => i,
            None => {
                self.items.push(m);
                self.items.len() - 1
            }
        }
    }

    /// Records a closed round's choices (nothing for a round without likes or rejections).
    pub fn observe(&mut self, candidates: &[usize], liked: &[usize], rejected: &[usize]) {
        let rejected: Vec<usize> = rejected.iter().copied().filter(|r| !liked.contains(r)).collect();
        let unmarked: Vec<usize> =
            candidates.iter().copied().filter(|c| !liked.contains(c) && !rejected.contains(c)).collect();
        let add = |a: usize, b: usize, weight: f64, this: &mut Learner| {
            let (winner, loser) = (this.item(a), this.item(b));
            this.choices.push(Choice { winner, loser, weight });
        };
        for &l in liked {
            for &r in &rejected {
                add(l, r, WEIGHT_STRONG, self);
            }
            for &u in &unmarked {
                add(l, u, WEIGHT_WEAK, self);
            }
        }
        for &u in &unmarked {
            for &r in &rejected {
                add(u, r, WEIGHT_WEAK, self);
            }
        }
    }

    /// Fits the posterior to the choices so far, the prior chosen by the evidence.
    pub fn fit(&mut self, bank: &FeatureBank, rel_z: &[f64]) {
        if self.choices.is_empty() {
            self.fit = None;
            return;
        }
        let n = self.items.len();
        let mut buf = Vec::new();
        let rows: Vec<Vec<f64>> = self
            .items
            .iter()
            .map(|&m| {
                features(bank, rel_z, m, &mut buf);
                buf.clone()
            })
            .collect();
        let dim = rows[0].len();
        let phi = DMatrix::from_fn(n, dim, |i, j| rows[i][j]);
        let grid = match self.fixed_prior {
            Some(p) => vec![p],
            None => Prior::grid(),
        };
        let (p, l, r) = (bank.dim + 1, bank.local_dim, bank.system_dim);
        debug_assert_eq!(dim, p + l + r);
        // The evidence of every prior (in function space, cheap), then the weights' posterior
        // under the best one (ties to the first, the smaller and simpler prior), or the next
        // best where a matrix is not positive definite.
        let mut modes: Vec<(usize, Vec<f64>, Mode)> = grid
            .iter()
            .enumerate()
            .filter_map(|(i, prior)| {
                let lambda = prior.variances(p, l, r);
                self.mode(&phi, &lambda).map(|m| (i, lambda, m))
            })
            .collect();
        modes.sort_by(|a, b| b.2.evidence.total_cmp(&a.2.evidence).then(a.0.cmp(&b.0)));
        self.fit = modes.into_iter().find_map(|(_, lambda, m)| weights(&phi, &lambda, m));
    }

    /// The Laplace approximation under one prior, in function space: the mode of the latent
    /// at the judged items, the likelihood's Hessian there and the approximate log evidence.
    /// None if a matrix is not positive definite.
    fn mode(&self, phi: &DMatrix<f64>, lambda: &[f64]) -> Option<Mode> {
        let n = phi.nrows();
        let lam = DMatrix::from_diagonal(&DVector::from_column_slice(lambda));
        let k = phi * &lam * phi.transpose() + DMatrix::identity(n, n) * 1e-8;
        let k_chol = k.clone().cholesky()?;
        let k_inv = k_chol.inverse();
        let hessian = |f: &DVector<f64>, w: &mut DMatrix<f64>, g: &mut DVector<f64>| -> f64 {
            w.fill(0.0);
            g.fill(0.0);
            let mut loglik = 0.0;
            for c in &self.choices {
                let z = f[c.winner] - f[c.loser];
                let p = sigmoid(z);
                loglik += c.weight * ln_sigmoid(z);
                g[c.winner] += c.weight * (1.0 - p);
                g[c.loser] -= c.weight * (1.0 - p);
                let h = c.weight * p * (1.0 - p);
                w[(c.winner, c.winner)] += h;
                w[(c.loser, c.loser)] += h;
                w[(c.winner, c.loser)] -= h;
                w[(c.loser, c.winner)] -= h;
            }
            loglik
        };
        let mut f = DVector::<f64>::zeros(n);
        let mut w = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        for _ in 0..50 {
            hessian(&f, &mut w, &mut g);
            let next = (&k_inv + &w).cholesky()?.solve(&(&w * &f + &g));
            let step = (&next - &f).amax();
            f = next;
            if step < 1e-8 {
                break;
            }
        }
        let loglik = hessian(&f, &mut w, &mut g);
        let a_chol = (&k_inv + &w).cholesky()?;
        let alpha = &k_inv * &f;
        // ln|I + K W| = ln|K| + ln|K^-1 + W|.
        let ln_det = |l: &DMatrix<f64>| 2.0 * (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>();
        let evidence = loglik - 0.5 * f.dot(&alpha) - 0.5 * (ln_det(&k_chol.l()) + ln_det(&a_chol.l()));
        Some(Mode { alpha, w, evidence })
    }

    /// The posterior mean and sd of the taste at each of `segments` (0 and the prior's sd
    /// before any choice is fitted).
    pub fn posterior(&self, bank: &FeatureBank, rel_z: &[f64], segments: &[usize]) -> Vec<(f64, f64)> {
        use rayon::prelude::*;
        let Some(fit) = &self.fit else { return vec![(0.0, f64::NAN); segments.len()] };
        segments
            .par_iter()
            .map_init(Vec::new, |buf, &m| {
                features(bank, rel_z, m, buf);
                let x = DVector::from_column_slice(buf);
                (fit.mean.dot(&x), fit.cov_l.tr_mul(&x).norm())
            })
            .collect()
    }

    /// The preference term of each of `pool`: the upper confidence bound `mean + KAPPA sd` of
    /// the posterior taste there, in the taste's own units (the search puts it on [0, 1] over
    /// the pool, as every term, by `search.terms`); all 0 before any choice (nothing is learned
    /// yet, so music fit and variety choose, as in the paper's first round). A segment the
    /// posterior is sure about scores by its mean; one it is unsure about scores higher by its
    /// sd, and since the local and system parts' prior variance is the same everywhere,
    /// uncertainty lies wherever the choices have not reached, not only at the edges of the
    /// database.
    pub fn upper_bound(&self, bank: &FeatureBank, rel_z: &[f64], pool: &[usize]) -> Vec<f64> {
        if self.fit.is_none() {
            return vec![0.0; pool.len()];
        }
        self.posterior(bank, rel_z, pool).into_iter().map(|(mean, sd)| mean + KAPPA * sd).collect()
    }

    /// What the learner has learned so far, in the bank's named descriptions: the correlation
    /// over `pool` between the posterior mean and each description (and the bar's music fit),
    /// the `top` strongest by size, in plain words. Empty before any choice.
    pub fn explain(&self, bank: &FeatureBank, rel_z: &[f64], pool: &[usize], top: usize) -> Vec<(String, f64)> {
        if self.fit.is_none() || pool.len() < 3 {
            return Vec::new();
        }
        let mean: Vec<f64> = self.posterior(bank, rel_z, pool).into_iter().map(|(m, _)| m).collect();
        let mut named: Vec<(String, f64)> = bank
            .columns
            .iter()
            .zip(&bank.z)
            .map(|(c, z)| (plain_name(c), pearson(&mean, &pool.iter().map(|&m| z[m]).collect::<Vec<_>>())))
            .chain([(
                "fit to the music".to_string(),
                pearson(&mean, &pool.iter().map(|&m| rel_z[m]).collect::<Vec<_>>()),
            )])
            .filter(|(_, r)| r.is_finite())
            .collect();
        named.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()).then(a.0.cmp(&b.0)));
        named.truncate(top);
        named
    }
}

/// The latent's mode under one prior, as the weights' posterior needs it.
struct Mode {
    /// `K^-1 f^`.
    alpha: DVector<f64>,
    /// The likelihood's Hessian at the mode.
    w: DMatrix<f64>,
    evidence: f64,
}

/// The weights' posterior under a prior and its mode: mean `Lambda Phi' alpha`, covariance
/// `(Lambda^-1 + Phi' W Phi)^-1`; a weight whose prior variance is 0 stays 0. None if a matrix
/// is not positive definite.
fn weights(phi: &DMatrix<f64>, lambda: &[f64], mode: Mode) -> Option<Fit> {
    let n = phi.nrows();
    let lam = DMatrix::from_diagonal(&DVector::from_column_slice(lambda));
    let mean = &lam * phi.transpose() * &mode.alpha;
    let dim = lambda.len();
    let live: Vec<usize> = (0..dim).filter(|&j| lambda[j] > 0.0).collect();
    let phi_live = DMatrix::from_fn(n, live.len(), |i, j| phi[(i, live[j])]);
    let prec = DMatrix::from_diagonal(&DVector::from_iterator(live.len(), live.iter().map(|&j| 1.0 / lambda[j])))
        + phi_live.transpose() * &mode.w * &phi_live;
    let cov_live = prec.cholesky()?.inverse();
    let l_live = cov_live.cholesky()?.l();
    let mut cov_l = DMatrix::<f64>::zeros(dim, dim);
    for (a, &i) in live.iter().enumerate() {
        for (b, &j) in live.iter().enumerate() {
            cov_l[(i, j)] = l_live[(a, b)];
        }
    }
    Some(Fit { mean, cov_l })
}

/// A bank column in words a choreographer reads.
pub fn plain_name(column: &str) -> String {
    match column {
        "intensity" => "intensity".into(),
        "foot_speed" => "foot speed".into(),
        "arm_energy" => "arm energy".into(),
        "vertical_bounce" => "bounce".into(),
        "turn_rate" => "turning".into(),
        "travel" => "travel across the floor".into(),
        "intensity_percentile" => "overall intensity".into(),
        "role_lead" => "the lead's part".into(),
        c => c.replace('_', " "),
    }
}
