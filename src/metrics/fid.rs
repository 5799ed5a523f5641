//! Fréchet distance and diversity of feature distributions (FID_k, FID_g, Div_k, Div_g), as
//! dance papers compute them: features z-scored with the reference set's statistics, then
//! `FID = |mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2))` and Div = mean pairwise distance.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A distribution comparison, with what it was computed on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureScores {
    pub fid: f64,
    /// Diversity of the evaluated clips.
    pub div: f64,
    /// Diversity of the reference clips (for scale).
    pub div_reference: f64,
    pub clips: usize,
    pub reference_clips: usize,
}

fn mean_cov(rows: &[Vec<f64>]) -> (DVector<f64>, DMatrix<f64>) {
    let d = rows[0].len();
    let n = rows.len();
    let mut mu = DVector::zeros(d);
    for r in rows {
        for k in 0..d {
            mu[k] += r[k] / n as f64;
        }
    }
    let mut c = DMatrix::zeros(d, d);
    for r in rows {
        for a in 0..d {
            let da = r[a] - mu[a];
            for b in 0..d {
                c[(a, b)] += da * (r[b] - mu[b]);
            }
        }
    }
    let denom = (n.max(2) - 1) as f64;
    (mu, c / denom)
}

fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let sym = (m + m.transpose()) * 0.5;
    let e = nalgebra::SymmetricEigen::new(sym);
    let vals = e.eigenvalues.map(|v| v.max(0.0).sqrt());
    &e.eigenvectors * DMatrix::from_diagonal(&vals) * e.eigenvectors.transpose()
}

/// Fréchet distance between two sets of feature vectors (rows).
pub fn frechet_distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    if a.len() < 2 || b.len() < 2 {
        return f64::NAN;
    }
    let (ma, ca) = mean_cov(a);
    let (mb, cb) = mean_cov(b);
    let diff = &ma - &mb;
    // tr((Ca Cb)^(1/2)) = tr((Ca^(1/2) Cb Ca^(1/2))^(1/2)), symmetric PSD.
    let sa = sqrt_psd(&ca);
    let inner = &sa * &cb * &sa;
    let cross = sqrt_psd(&inner).trace();
    (diff.dot(&diff) + ca.trace() + cb.trace() - 2.0 * cross).max(0.0)
}

/// Mean pairwise Euclidean distance.
pub fn diversity(rows: &[Vec<f64>]) -> f64 {
    let mut s = 0.0;
    let mut n = 0usize;
    for i in 0..rows.len() {
        for j in i + 1..rows.len() {
            s += rows[i].iter().zip(&rows[j]).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// Z-scores both sets with the reference set's per-dimension mean and deviation, then scores.
/// None when either set has fewer than 2 clips (no covariance).
pub fn score(eval: &[Vec<f32>], reference: &[Vec<f32>]) -> Option<FeatureScores> {
    if eval.len() < 2 || reference.len() < 2 {
        return None;
    }
    let (a, b) = z_scored(eval, reference);
    Some(FeatureScores {
        fid: frechet_distance(&a, &b),
        div: diversity(&a),
        div_reference: diversity(&b),
        clips: a.len(),
        reference_clips: b.len(),
    })
}

/// The unbiased estimate of the squared MMD with KID's kernel `k(x, y) = (x.y / d + 1)^3`
/// (Binkowski et al. 2018): within-set sums leave out the diagonal. NaN for fewer than 2 rows
/// on either side.
pub fn kernel_distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    if a.len() < 2 || b.len() < 2 {
        return f64::NAN;
    }
    let d = a[0].len().max(1) as f64;
    let k = |x: &[f64], y: &[f64]| (x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>() / d + 1.0).powi(3);
    let within = |s: &[Vec<f64>]| {
        let mut t = 0.0;
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                t += k(&s[i], &s[j]);
            }
        }
        2.0 * t / (s.len() * (s.len() - 1)) as f64
    };
    let mut cross = 0.0;
    for x in a {
        for y in b {
            cross += k(x, y);
        }
    }
    within(a) + within(b) - 2.0 * cross / (a.len() * b.len()) as f64
}

/// A mean over repeated subsamples and the 95 % range of those subsamples' values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Spread {
    pub fn of(v: &[f64]) -> Spread {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return Spread { mean: f64::NAN, lo: f64::NAN, hi: f64::NAN };
        }
        s.sort_by(f64::total_cmp);
        let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
        Spread { mean: s.iter().sum::<f64>() / s.len() as f64, lo: q(0.025), hi: q(0.975) }
    }

    /// `mean [lo, hi]` with the given decimals.
    pub fn show(&self, decimals: usize) -> String {
        format!("{:.d$} [{:.d$}, {:.d$}]", self.mean, self.lo, self.hi, d = decimals)
    }

    pub fn overlaps(&self, other: &Spread) -> bool {
        self.lo <= other.hi && other.lo <= self.hi
    }
}

/// FID, KID and Div of a group on a fixed number of clips: `clips` drawn without replacement,
/// `subsamples` times, each scored against the whole reference set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EqualCountScores {
    pub fid: Spread,
    pub kid: Spread,
    pub div: Spread,
    /// Clips in each subsample, and the subsamples drawn.
    pub clips: usize,
    pub subsamples: usize,
    /// Clips the group has, and the reference has.
    pub group_clips: usize,
    pub reference_clips: usize,
}

/// Z-scores both sets with the reference's per-dimension mean and (population) deviation; a
/// dimension the reference does not vary in becomes 0.
pub fn z_scored(eval: &[Vec<f32>], reference: &[Vec<f32>]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let d = reference.first().map(|r| r.len()).unwrap_or(0);
    let n = reference.len() as f64;
    let mut mu = vec![0.0f64; d];
    let mut var = vec![0.0f64; d];
    for r in reference {
        for k in 0..d {
            mu[k] += r[k] as f64 / n;
        }
    }
    for r in reference {
        for k in 0..d {
            var[k] += (r[k] as f64 - mu[k]).powi(2) / n;
        }
    }
    let norm = |rows: &[Vec<f32>]| -> Vec<Vec<f64>> {
        rows.iter()
            .map(|r| (0..d).map(|k| if var[k] > 1e-12 { (r[k] as f64 - mu[k]) / var[k].sqrt() } else { 0.0 }).collect())
            .collect()
    };
    (norm(eval), norm(reference))
}

/// [`EqualCountScores`] of `eval` against `reference` (None when either has fewer than 2 clips
/// or `clips` is below 2 or above the group's count). Deterministic for a seed.
pub fn score_at(
    eval: &[Vec<f32>],
    reference: &[Vec<f32>],
    clips: usize,
    subsamples: usize,
    seed: u64,
) -> Option<EqualCountScores> {
    score_draws(eval, reference, clips, subsamples, seed, false)
}

/// [`score_at`] of the reference set against itself, each draw scored against the clips it
/// left out (so that no clip is compared with itself: the floor a real sample of that count
/// scores). Needs `clips + 2` clips at least.
pub fn score_held_out(reference: &[Vec<f32>], clips: usize, subsamples: usize, seed: u64) -> Option<EqualCountScores> {
    if clips + 2 > reference.len() {
        return None;
    }
    score_draws(reference, reference, clips, subsamples, seed, true)
}

fn score_draws(
    eval: &[Vec<f32>],
    reference: &[Vec<f32>],
    clips: usize,
    subsamples: usize,
    seed: u64,
    held_out: bool,
) -> Option<EqualCountScores> {
    use rand::{SeedableRng, seq::SliceRandom};
    if eval.len() < 2 || reference.len() < 2 || clips < 2 || clips > eval.len() {
        return None;
    }
    let (a, b) = z_scored(eval, reference);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut idx: Vec<usize> = (0..a.len()).collect();
    let (mut fid, mut kid, mut div) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..subsamples.max(1) {
        idx.shuffle(&mut rng);
        let sub: Vec<Vec<f64>> = idx[..clips].iter().map(|&i| a[i].clone()).collect();
        let rest: Vec<Vec<f64>>;
        let against = if held_out {
            rest = idx[clips..].iter().map(|&i| b[i].clone()).collect();
            &rest
        } else {
            &b
        };
        fid.push(frechet_distance(&sub, against));
        kid.push(kernel_distance(&sub, against));
        div.push(diversity(&sub));
    }
    let reference_clips = if held_out { b.len() - clips } else { b.len() };
    Some(EqualCountScores {
        fid: Spread::of(&fid),
        kid: Spread::of(&kid),
        div: Spread::of(&div),
        clips,
        subsamples: subsamples.max(1),
        group_clips: a.len(),
        reference_clips,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kid_is_unbiased_where_fid_is_not() {
        // Two samples of one distribution: KID's mean over draws is near 0 at any size, FID's
        // falls as the sample grows.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut draw = |n: usize| -> Vec<Vec<f64>> {
            (0..n).map(|_| (0..4).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect()).collect()
        };
        let reference = draw(400);
        let (mut kid_small, mut fid_small, mut fid_large) = (0.0, 0.0, 0.0);
        for _ in 0..40 {
            kid_small += kernel_distance(&draw(10), &reference) / 40.0;
            fid_small += frechet_distance(&draw(10), &reference) / 40.0;
            fid_large += frechet_distance(&draw(100), &reference) / 40.0;
        }
        assert!(kid_small.abs() < 0.02, "KID at 10 clips {kid_small}");
        assert!(fid_small > 3.0 * fid_large, "FID at 10 {fid_small} vs at 100 {fid_large}");
        let shifted: Vec<Vec<f64>> = draw(50).into_iter().map(|r| r.into_iter().map(|x| x + 0.5).collect()).collect();
        assert!(kernel_distance(&shifted, &reference) > 0.05);
    }

    #[test]
    fn frechet_of_identical_sets_is_zero_and_grows_with_shift() {
        let a: Vec<Vec<f64>> = (0..50).map(|i| vec![(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()]).collect();
        assert!(frechet_distance(&a, &a) < 1e-9);
        let b: Vec<Vec<f64>> = a.iter().map(|r| vec![r[0] + 2.0, r[1]]).collect();
        assert!((frechet_distance(&a, &b) - 4.0).abs() < 1e-6);
    }
}
