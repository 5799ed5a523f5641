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
    let d = reference[0].len();
    let mut mu = vec![0.0f64; d];
    let mut sd = vec![0.0f64; d];
    for r in reference {
        for k in 0..d {
            mu[k] += r[k] as f64 / reference.len() as f64;
        }
    }
    for r in reference {
        for k in 0..d {
            sd[k] += (r[k] as f64 - mu[k]).powi(2) / reference.len() as f64;
        }
    }
    let norm = |rows: &[Vec<f32>]| -> Vec<Vec<f64>> {
        rows.iter().map(|r| (0..d).map(|k| if sd[k] > 1e-12 { (r[k] as f64 - mu[k]) / sd[k].sqrt() } else { 0.0 }).collect()).collect()
    };
    let a = norm(eval);
    let b = norm(reference);
    Some(FeatureScores { fid: frechet_distance(&a, &b), div: diversity(&a), div_reference: diversity(&b), clips: a.len(), reference_clips: b.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frechet_of_identical_sets_is_zero_and_grows_with_shift() {
        let a: Vec<Vec<f64>> = (0..50).map(|i| vec![(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()]).collect();
        assert!(frechet_distance(&a, &a) < 1e-9);
        let b: Vec<Vec<f64>> = a.iter().map(|r| vec![r[0] + 2.0, r[1]]).collect();
        assert!((frechet_distance(&a, &b) - 4.0).abs() < 1e-6);
    }
}
