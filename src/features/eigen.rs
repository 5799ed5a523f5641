//! Eigen features of a segment and the eigen-based similarity (METHOD.md section 3).
//!
//! X_m: the segment's body joint positions relative to the root, turned so that the root faces
//! +Z at the segment's first frame, one row per frame. C_m = cov(X_m); eigenpairs sorted by
//! eigenvalue (descending), each eigenvector's sign fixed so that its largest-magnitude
//! component is positive; the top k kept. `Sim(a,b) = sum_i w_i |<u_i(a), u_i(b)>|` with w_i the
//! database mean of `lambda_i / sum(lambda)`, renormalised over the top k; `D = sqrt(2 - 2 Sim)`.
//! One refinement over the stand-in's plain formula: eigenvectors of nearly tied eigenvalues
//! are compared as the subspace they span (see [`EigenTable::sim`]).

use glam::Vec3;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::body::BodyFrames;
use crate::motion::MotionDatabase;
use crate::util::pod::PodVec;

/// Eigenvalues closer than this ratio count as tied (their eigenvectors are compared as a
/// subspace).
pub const TIE_RATIO: f32 = 1.1;

/// The eigen features of every segment.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EigenTable {
    pub k: usize,
    /// Dimension of each eigenvector (3 x feature joints).
    pub dim: usize,
    /// `segments x k` eigenvalues, descending per segment.
    pub values: PodVec<f32>,
    /// `segments x k x dim` unit eigenvectors.
    pub vectors: PodVec<f32>,
    /// Weights w_i, summing to 1.
    pub weights: Vec<f64>,
    /// Fraction of the total variance the top k explain, database mean.
    pub explained: f64,
}

/// Top-k eigenpairs (values descending, sign-fixed unit vectors) of the covariance of the rows
/// of `x` (`rows x dim`, row-major). Also returns the sum of all eigenvalues.
pub fn top_eigenpairs(x: &[f32], rows: usize, dim: usize, k: usize) -> (Vec<f64>, Vec<Vec<f64>>, f64) {
    let mut mean = vec![0.0f64; dim];
    for r in 0..rows {
        for d in 0..dim {
            mean[d] += x[r * dim + d] as f64;
        }
    }
    for m in &mut mean {
        *m /= rows.max(1) as f64;
    }
    let mut c = DMatrix::<f64>::zeros(dim, dim);
    let mut row = vec![0.0f64; dim];
    for r in 0..rows {
        for d in 0..dim {
            row[d] = x[r * dim + d] as f64 - mean[d];
        }
        for a in 0..dim {
            let ra = row[a];
            if ra == 0.0 {
                continue;
            }
            for b in a..dim {
                c[(a, b)] += ra * row[b];
            }
        }
    }
    let denom = (rows.max(2) - 1) as f64;
    for a in 0..dim {
        for b in a..dim {
            let v = c[(a, b)] / denom;
            c[(a, b)] = v;
            c[(b, a)] = v;
        }
    }
    let eig = nalgebra::SymmetricEigen::new(c);
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]).then(a.cmp(&b)));
    let total: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum();
    let mut values = Vec::with_capacity(k);
    let mut vectors = Vec::with_capacity(k);
    for &i in order.iter().take(k) {
        let mut v: Vec<f64> = eig.eigenvectors.column(i).iter().cloned().collect();
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-300);
        for a in &mut v {
            *a /= norm;
        }
        // Sign fix: the largest-magnitude component is positive (first such on ties).
        let mut big = 0;
        for (d, a) in v.iter().enumerate() {
            if a.abs() > v[big].abs() + 1e-12 {
                big = d;
            }
        }
        if v[big] < 0.0 {
            for a in &mut v {
                *a = -*a;
            }
        }
        values.push(eig.eigenvalues[i].max(0.0));
        vectors.push(v);
    }
    while values.len() < k {
        values.push(0.0);
        vectors.push(vec![0.0; dim]);
    }
    (values, vectors, total)
}

/// The normalised motion matrix X_m of a segment (`frames x 3J`, row-major).
pub fn segment_matrix(db: &MotionDatabase, body: &BodyFrames, seg: usize) -> (Vec<f32>, usize) {
    let s = &db.segments[seg];
    let yaw = BodyFrames::facing_yaw(db, s.take, s.start_frame);
    let mut pts: Vec<Vec3> = Vec::new();
    let dim = 3 * body.joint_names.len();
    let rows = s.end_frame - s.start_frame;
    let mut x = Vec::with_capacity(rows * dim);
    for f in s.start_frame..s.end_frame {
        body.normalised_positions(db, s.take, f, yaw, &mut pts);
        for p in pts.iter().skip(1) {
            x.extend_from_slice(&[p.x, p.y, p.z]);
        }
    }
    (x, rows)
}

impl EigenTable {
    pub fn compute(db: &MotionDatabase, body: &BodyFrames, k: usize) -> EigenTable {
        let dim = 3 * body.joint_names.len();
        let k = k.min(dim).max(1);
        let per: Vec<(Vec<f64>, Vec<Vec<f64>>, f64)> = (0..db.segments.len())
            .into_par_iter()
            .map(|seg| {
                let (x, rows) = segment_matrix(db, body, seg);
                top_eigenpairs(&x, rows, dim, k)
            })
            .collect();
        Self::from_pairs(per, k, dim)
    }

    /// Assembles the table from per-segment eigenpairs (values, vectors, total variance).
    pub fn from_pairs(per: Vec<(Vec<f64>, Vec<Vec<f64>>, f64)>, k: usize, dim: usize) -> EigenTable {
        let n = per.len();
        let mut weights = vec![0.0f64; k];
        let mut explained = 0.0;
        for (vals, _, total) in &per {
            if *total > 0.0 {
                for i in 0..k {
                    weights[i] += vals[i] / total;
                }
                explained += vals.iter().sum::<f64>() / total;
            }
        }
        let wsum: f64 = weights.iter().sum();
        for w in &mut weights {
            *w = if wsum > 0.0 { *w / wsum } else { 1.0 / k as f64 };
        }
        let mut values = Vec::with_capacity(n * k);
        let mut vectors = Vec::with_capacity(n * k * dim);
        for (vals, vecs, _) in per {
            values.extend(vals.iter().map(|&v| v as f32));
            for v in vecs {
                vectors.extend(v.iter().map(|&a| a as f32));
            }
        }
        EigenTable {
            k,
            dim,
            values: PodVec(values),
            vectors: PodVec(vectors),
            weights,
            explained: explained / n.max(1) as f64,
        }
    }

    pub fn len(&self) -> usize {
        if self.k == 0 || self.dim == 0 { 0 } else { self.vectors.len() / (self.k * self.dim) }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Eigenvector i of segment s.
    pub fn vector(&self, s: usize, i: usize) -> &[f32] {
        let o = (s * self.k + i) * self.dim;
        &self.vectors[o..o + self.dim]
    }

    /// Whether eigenvalues i and i+1 of segment s nearly tie (ratio below [`TIE_RATIO`]).
    fn tied(&self, s: usize, i: usize) -> bool {
        let (hi, lo) = (self.values[s * self.k + i], self.values[s * self.k + i + 1]);
        lo > 0.0 && hi < TIE_RATIO * lo
    }

    fn dot(&self, a: usize, i: usize, b: usize, j: usize) -> f32 {
        crate::util::dot_f32(self.vector(a, i), self.vector(b, j))
    }

    /// Sim(a, b) in [0, 1]: `sum_i w_i |<u_i(a), u_i(b)>|`.
    ///
    /// Where eigenvalues nearly tie (in either segment), their eigenvectors are not defined one
    /// by one, only the plane (or space) they span: a 1% change of the motion can turn them
    /// by 20 degrees within it. For such a group the term of each i is the length of `u_i`'s
    /// projection onto the other segment's group subspace, averaged both ways. It equals the
    /// plain term when nothing ties, is never smaller, and keeps Sim(a, a) = 1 and symmetry.
    pub fn sim(&self, a: usize, b: usize) -> f64 {
        let mut s = 0.0;
        let mut i = 0;
        while i < self.k {
            let mut end = i + 1;
            while end < self.k && (self.tied(a, end - 1) || self.tied(b, end - 1)) {
                end += 1;
            }
            if end == i + 1 {
                s += self.weights[i] * (self.dot(a, i, b, i).abs() as f64).min(1.0);
            } else {
                for g in i..end {
                    let ab: f64 = (i..end).map(|h| (self.dot(a, g, b, h) as f64).powi(2)).sum::<f64>().sqrt();
                    let ba: f64 = (i..end).map(|h| (self.dot(b, g, a, h) as f64).powi(2)).sum::<f64>().sqrt();
                    s += self.weights[g] * (0.5 * (ab + ba)).min(1.0);
                }
            }
            i = end;
        }
        s.clamp(0.0, 1.0)
    }

    /// D(a, b) = sqrt(2 - 2 Sim(a, b)), in [0, sqrt 2].
    pub fn dist(&self, a: usize, b: usize) -> f64 {
        (2.0 - 2.0 * self.sim(a, b)).max(0.0).sqrt()
    }

    /// The groups of segment `s`'s own nearly tied eigenvalues: `group[i]` is the first index of
    /// the run of ties that holds i.
    fn own_groups(&self, s: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::with_capacity(self.k);
        let mut i = 0;
        while i < self.k {
            let mut end = i + 1;
            while end < self.k && self.tied(s, end - 1) {
                end += 1;
            }
            for _ in i..end {
                out.push((i, end));
            }
            i = end;
        }
        out
    }

    /// The feedback kernel `K(a, b) = <f(a), f(b)>` of the projector feature map.
    ///
    /// `f(m)` concatenates, for each eigen index i, `sqrt(w_i) P_i(m) / sqrt(|G|)`, where
    /// `P_i(m)` is the orthogonal projector onto the span of the eigenvectors of m's tied group
    /// G that holds i (`u_i u_i^T` when nothing ties). A projector does not change when an
    /// eigenvector flips its sign or turns within its tied subspace, so f is sign-invariant as
    /// Sim is; and the weights sit inside f, so no normalisation of f can undo them. The
    /// Frobenius product of two projectors is `sum_{g in A, h in B} <u_g(a), u_h(b)>^2`, so
    /// `K(a, b) = sum_i w_i <P_i(a), P_i(b)> / sqrt(|G_a(i)| |G_b(i)|)`: the same k dot
    /// products Sim takes, never the `k x dim^2` floats of f itself. Every block of f has unit
    /// norm, so `K(a, a) = 1` (0 for a segment whose eigenvectors are all zero).
    pub fn projector_kernel(&self, a: usize, b: usize) -> f64 {
        let (ga, gb) = (self.own_groups(a), self.own_groups(b));
        let mut s = 0.0;
        for i in 0..self.k {
            let ((a0, a1), (b0, b1)) = (ga[i], gb[i]);
            let mut frob = 0.0f64;
            for g in a0..a1 {
                for h in b0..b1 {
                    frob += (self.dot(a, g, b, h) as f64).powi(2);
                }
            }
            s += self.weights[i] * frob / (((a1 - a0) * (b1 - b0)) as f64).sqrt();
        }
        s
    }

    /// The feedback vectors used before 2026-12-15, kept only so that `db inspect` can show
    /// how far they were from Sim: `sqrt(w_i) * u_i` concatenated (signs as the sign rule left
    /// them), then z-scored per column, which cancels the weights.
    pub fn signed_zscored_vectors(&self) -> (Vec<f32>, usize) {
        let n = self.len();
        let d = self.k * self.dim;
        let mut out = Vec::with_capacity(n * d);
        for s in 0..n {
            for i in 0..self.k {
                let w = self.weights[i].sqrt() as f32;
                out.extend(self.vector(s, i).iter().map(|v| v * w));
            }
        }
        super::kinetic::z_score_columns(&mut out, n, d);
        (out, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A table of random unit eigenvectors (no ties: distinct eigenvalues).
    fn random_table(n: usize, k: usize, dim: usize, seed: u64) -> EigenTable {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let per = (0..n)
            .map(|_| {
                let values: Vec<f64> = (0..k).map(|i| 10.0 / (1.0 + i as f64) * 1.5f64.powi(-(i as i32))).collect();
                let vectors = (0..k)
                    .map(|_| {
                        let v: Vec<f64> = (0..dim).map(|_| rng.random::<f64>() - 0.5).collect();
                        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
                        v.iter().map(|a| a / norm).collect()
                    })
                    .collect();
                let total = values.iter().sum::<f64>() * 1.25;
                (values, vectors, total)
            })
            .collect();
        EigenTable::from_pairs(per, k, dim)
    }

    #[test]
    fn projector_kernel_is_the_explicit_feature_map() {
        let t = random_table(4, 3, 5, 1);
        // f(m) written out: sqrt(w_i) u_i u_i^T per index, flattened.
        let f = |m: usize| -> Vec<f64> {
            let mut v = Vec::new();
            for i in 0..t.k {
                let u = t.vector(m, i);
                for a in 0..t.dim {
                    for b in 0..t.dim {
                        v.push(t.weights[i].sqrt() * u[a] as f64 * u[b] as f64);
                    }
                }
            }
            v
        };
        for a in 0..4 {
            assert!((t.projector_kernel(a, a) - 1.0).abs() < 1e-5);
            for b in 0..4 {
                let explicit: f64 = f(a).iter().zip(f(b)).map(|(x, y)| x * y).sum();
                assert!((t.projector_kernel(a, b) - explicit).abs() < 1e-5, "{a} {b}");
            }
        }
    }

    #[test]
    fn projector_kernel_ignores_eigenvector_signs() {
        let mut t = random_table(3, 3, 6, 2);
        let before: Vec<f64> = (0..3).map(|b| t.projector_kernel(0, b)).collect();
        // Flip segment 0's second eigenvector.
        let o = t.k * t.dim + t.dim;
        for x in &mut t.vectors.0[o..o + t.dim] {
            *x = -*x;
        }
        for b in 0..3 {
            assert!((t.projector_kernel(0, b) - before[b]).abs() < 1e-6);
        }
    }

    proptest! {
        /// The covariance recomposed from all eigenpairs equals the covariance.
        #[test]
        fn eigenpairs_recompose_the_covariance(data in prop::collection::vec(-1.0f32..1.0, 40 * 4)) {
            let (vals, vecs, total) = top_eigenpairs(&data, 40, 4, 4);
            let mut mean = [0.0f64; 4];
            for r in 0..40 { for d in 0..4 { mean[d] += data[r * 4 + d] as f64 / 40.0; } }
            for a in 0..4 {
                for b in 0..4 {
                    let cov: f64 = (0..40).map(|r| (data[r*4+a] as f64 - mean[a]) * (data[r*4+b] as f64 - mean[b])).sum::<f64>() / 39.0;
                    let rec: f64 = (0..4).map(|i| vals[i] * vecs[i][a] * vecs[i][b]).sum();
                    prop_assert!((cov - rec).abs() < 1e-9, "{} vs {}", cov, rec);
                }
            }
            prop_assert!((vals.iter().sum::<f64>() - total).abs() < 1e-9);
            for w in vals.windows(2) { prop_assert!(w[0] >= w[1]); }
            for v in &vecs {
                let big = v.iter().cloned().fold(0.0f64, |m, a| if a.abs() > m.abs() { a } else { m });
                prop_assert!(big >= 0.0);
            }
        }
    }
}
