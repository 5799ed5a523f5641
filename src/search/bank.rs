//! The feature bank: every description the project has of a segment, in one small space that
//! a learned taste ([`super::learned`]) is a function on.
//!
//! Columns, before reduction (each z-scored over the segments that may be shown, capture
//! glitches left out; a column constant over them is 0):
//!
//! - `eigen`, `eigen_coordinate_1..8`: the system's own similarity as coordinates, by classical
//!   multidimensional scaling of the eigen D between segments (landmark MDS, de Silva and
//!   Tenenbaum 2004, over at most [`MDS_LANDMARKS`] segments): a taste for closeness in D is a
//!   taste for a place in the bank;
//! - `kinetic`, `kinetic_1..72`: the AIST++/Bailando kinetic features (per joint: horizontal
//!   and vertical kinetic energy, acceleration);
//! - `geometric`, `geometric_1..32`: Mueller et al.'s boolean relations, averaged over the
//!   segment;
//! - `taste`: `intensity`, `foot_speed`, `arm_energy`, `vertical_bounce`, `turn_rate`,
//!   `travel`, the named properties of [`super::taste`];
//! - `music`, `intensity_percentile`: where the segment's intensity lies among the database's
//!   (a bar's music fit is this against the bar's loudness; the learner adds the bar's own fit
//!   at search time);
//! - `role`, `role_lead`: 1 for a take labelled `role = "lead"`, else 0 (constant, so 0, on a
//!   database without roles).
//!
//! Each block is weighted by `1 / sqrt(columns)`, so that every block carries the same total
//! variance and 72 kinetic columns do not drown 6 named ones. The weighted columns are then
//! reduced by PCA over the database (covariance over the segments that may be shown,
//! eigenpairs by nalgebra, sorted, each component's largest loading made positive): the
//! smallest number of components that explain [`EXPLAINED`] of the variance, between
//! [`MIN_DIM`] and [`MAX_DIM`]. Scores keep their variance (no whitening), so distances in the
//! bank are the weighted z-scores' distances, less what the dropped components held.
//!
//! Beside the reduced scores, the bank holds two blocks of kernel coordinates, each a
//! Nystroem map over up to [`SYSTEM_LANDMARKS`] segments spread evenly (Williams and Seeger
//! 2001): `phi(m) = Lambda^-1/2 U' K(landmarks, m)`, the top eigenpairs of the landmarks'
//! kernel matrix, so that `phi(a) . phi(b)` approximates `K(a, b)`:
//!
//! - the **system block** ([`SYSTEM_DIM`] coordinates): the system's own feedback kernel (the
//!   cosine-normalised `K` that Rocchio's query lives in, `K(m, m) = 1`). A taste that is a
//!   closeness in the system's own similarity (a hidden segment sought by D) is linear in
//!   these coordinates;
//! - the **local block** ([`LOCAL_DIM`] coordinates): a squared-exponential kernel over the
//!   scores scaled to unit variance, `exp(-|x_a - x_b|^2 / (2 l^2))`, its length `l` the
//!   median distance between the landmarks. A taste with its best anywhere, inside the
//!   database too, is smooth in these coordinates.
//!
//! Since `|phi(m)|^2` is at most about `K(m, m) = 1` (the share of it the kept components
//! hold, smaller for a segment far from every landmark: 0.5 to 1 for the system block on the
//! salsa set; 98 % of the landmarks' trace for the local one on the sample), a taste drawn on
//! either block has much the same prior variance everywhere: unlike a linear or quadratic
//! taste, it is not largest at the edges of the database. Landmarks are every allowed segment
//! up to [`SYSTEM_LANDMARKS`], else every k-th (432 allowed segments give 216).
//!
//! Deterministic: the same database gives the same bank, bit for bit. Built once per process
//! and database ([`bank_for`], keyed by the database's content key).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use super::taste::{PROPERTIES, TasteTable};
use crate::features::Database;

/// Coordinates of the `eigen` block (classical MDS of D; fewer where D has fewer positive
/// eigenvalues).
pub const MDS_DIM: usize = 8;
/// Landmarks of the MDS: every allowed segment up to this many, else this many spread evenly.
pub const MDS_LANDMARKS: usize = 1500;

/// The share of the weighted columns' variance the kept components explain (at least).
pub const EXPLAINED: f64 = 0.9;
/// Fewest components kept.
pub const MIN_DIM: usize = 2;
/// Most components kept.
pub const MAX_DIM: usize = 16;

/// Segments the system and local blocks' Nystroem maps are built on (every allowed one up to
/// this many).
pub const SYSTEM_LANDMARKS: usize = 400;
/// Most coordinates of the system block.
pub const SYSTEM_DIM: usize = 32;
/// Most coordinates of the local block.
pub const LOCAL_DIM: usize = 32;

/// The reduced bank: `segments x dim` scores, and what the columns were.
#[derive(Clone, Debug)]
pub struct FeatureBank {
    pub segments: usize,
    pub dim: usize,
    /// `segments x dim`, row-major.
    pub scores: Vec<f64>,
    /// Each component's sd over the segments the bank was built over.
    pub sd: Vec<f64>,
    /// The columns before reduction, by name, and their z-scores (`columns x segments`): what
    /// a learned taste is explained in.
    pub columns: Vec<String>,
    pub z: Vec<Vec<f64>>,
    /// The share of the weighted variance the kept components explain.
    pub explained: f64,
    /// Coordinates of the system block (`segments x system_dim`, row-major): their dot product
    /// approximates the system's normalised feedback kernel.
    pub system: Vec<f64>,
    pub system_dim: usize,
    /// The share of the landmarks' kernel trace the system block keeps.
    pub system_explained: f64,
    /// Coordinates of the local block (`segments x local_dim`, row-major): their dot product
    /// approximates a squared-exponential kernel over the bank's scores.
    pub local: Vec<f64>,
    pub local_dim: usize,
    /// The share of the landmarks' kernel trace the local block keeps.
    pub local_explained: f64,
    /// The local kernel's length: the median distance between landmarks in the bank.
    pub local_length: f64,
}

impl FeatureBank {
    /// Segment `m`'s scores.
    pub fn row(&self, m: usize) -> &[f64] {
        &self.scores[m * self.dim..(m + 1) * self.dim]
    }

    /// Segment `m`'s coordinates in the system block.
    pub fn system_row(&self, m: usize) -> &[f64] {
        &self.system[m * self.system_dim..(m + 1) * self.system_dim]
    }

    /// Segment `m`'s coordinates in the local block.
    pub fn local_row(&self, m: usize) -> &[f64] {
        &self.local[m * self.local_dim..(m + 1) * self.local_dim]
    }

    /// Builds the bank of a database from its tables and the taste properties, over the
    /// segments `allowed` (the z-scores' and the PCA's population).
    pub fn build(db: &Database, taste: &TasteTable, allowed: &[bool]) -> FeatureBank {
        let t = db.features();
        let n = db.segments.len();
        let mut blocks: Vec<(&str, Vec<(String, Vec<f64>)>)> = Vec::new();
        let mds = landmark_mds(db, allowed);
        blocks.push((
            "eigen",
            mds.into_iter().enumerate().map(|(i, c)| (format!("eigen_coordinate_{}", i + 1), c)).collect(),
        ));
        let kd = t.kinetic.dim;
        blocks.push((
            "kinetic",
            (0..kd)
                .map(|i| (format!("kinetic_{}", i + 1), (0..n).map(|m| t.kinetic.raw[m * kd + i] as f64).collect()))
                .collect(),
        ));
        let gd = taste.geometric.len().checked_div(n).unwrap_or(0);
        blocks.push((
            "geometric",
            (0..gd)
                .map(|i| (format!("geometric_{}", i + 1), (0..n).map(|m| taste.geometric[m * gd + i] as f64).collect()))
                .collect(),
        ));
        blocks.push((
            "taste",
            PROPERTIES.iter().enumerate().map(|(p, name)| (name.to_string(), taste.z[p].clone())).collect(),
        ));
        blocks.push(("music", vec![("intensity_percentile".to_string(), t.intensity_percentile.clone())]));
        let lead = (0..n).map(|m| f64::from(u8::from(db.segment_take(m).role() == Some("lead")))).collect();
        blocks.push(("role", vec![("role_lead".to_string(), lead)]));

        let mut columns = Vec::new();
        let mut z = Vec::new();
        let mut weighted: Vec<Vec<f64>> = Vec::new();
        for (_, cols) in &blocks {
            let w = 1.0 / (cols.len().max(1) as f64).sqrt();
            for (name, values) in cols {
                let zs = zscore(values, allowed);
                weighted.push(zs.iter().map(|v| v * w).collect());
                columns.push(name.clone());
                z.push(zs);
            }
        }
        let (scores, dim, explained) = pca(&weighted, allowed);
        let sd: Vec<f64> = (0..dim)
            .map(|j| {
                let v: Vec<f64> = (0..n).filter(|&m| allowed[m]).map(|m| scores[m * dim + j]).collect();
                let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
                (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / v.len().max(1) as f64).sqrt()
            })
            .collect();
        let (system, system_dim, system_explained) = system_block(db, allowed);
        let (local, local_dim, local_explained, local_length) = local_block(&scores, &sd, allowed);
        FeatureBank {
            segments: n,
            dim,
            scores,
            sd,
            columns,
            z,
            explained,
            system,
            system_dim,
            system_explained,
            local,
            local_dim,
            local_explained,
            local_length,
        }
    }
}

/// The system block: a Nystroem map of the cosine-normalised feedback kernel over landmarks
/// spread evenly among the allowed segments. Returns the coordinates (`n x dim`), dim and the
/// share of the landmarks' kernel trace kept.
fn system_block(db: &Database, allowed: &[bool]) -> (Vec<f64>, usize, f64) {
    use rayon::prelude::*;
    let t = db.features();
    let n = allowed.len();
    let diag: Vec<f64> = (0..n).into_par_iter().map(|m| t.feedback_kernel(m, m)).collect();
    nystroem(allowed, SYSTEM_DIM, |a, b| {
        let d = (diag[a] * diag[b]).sqrt();
        if d > 1e-30 { t.feedback_kernel(a, b) / d } else { 0.0 }
    })
}

/// The local block: a Nystroem map of the squared-exponential kernel
/// `exp(-|x_a - x_b|^2 / (2 l^2))` over the bank's scores scaled to unit variance (the
/// learned taste's coordinates but the bar's music fit), its length `l` the median distance
/// between the landmarks (the median heuristic: no constant to tune). Returns the coordinates, dim,
/// the share of the landmarks' kernel trace kept and the length.
fn local_block(scores: &[f64], sd: &[f64], allowed: &[bool]) -> (Vec<f64>, usize, f64, f64) {
    let dim = sd.len();
    let unit: Vec<f64> =
        scores.iter().enumerate().map(|(i, x)| if sd[i % dim] > 1e-12 { x / sd[i % dim] } else { 0.0 }).collect();
    let kept: Vec<usize> = (0..allowed.len()).filter(|&m| allowed[m]).collect();
    let row = |m: usize| &unit[m * dim..(m + 1) * dim];
    let d2 = |a: usize, b: usize| row(a).iter().zip(row(b)).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let marks = spread_evenly(&kept, SYSTEM_LANDMARKS);
    let mut dists: Vec<f64> =
        marks.iter().enumerate().flat_map(|(i, &a)| marks[i + 1..].iter().map(move |&b| d2(a, b).sqrt())).collect();
    if dists.is_empty() {
        return (Vec::new(), 0, 0.0, 0.0);
    }
    dists.sort_by(f64::total_cmp);
    let length = dists[dists.len() / 2].max(1e-9);
    let (local, local_dim, explained) =
        nystroem(allowed, LOCAL_DIM, |a, b| (-d2(a, b) / (2.0 * length * length)).exp());
    (local, local_dim, explained, length)
}

/// A Nystroem map (Williams and Seeger 2001) of `kernel` over up to [`SYSTEM_LANDMARKS`]
/// landmarks spread evenly among the allowed segments, its top `most` eigenpairs:
/// `phi(m) = Lambda^-1/2 U' K(landmarks, m)`. Returns the coordinates (`n x dim`), dim and the
/// share of the landmarks' kernel trace kept.
fn nystroem(allowed: &[bool], most: usize, kernel: impl Fn(usize, usize) -> f64 + Sync) -> (Vec<f64>, usize, f64) {
    use rayon::prelude::*;
    let n = allowed.len();
    let kept: Vec<usize> = (0..n).filter(|&m| allowed[m]).collect();
    if kept.len() < 2 {
        return (Vec::new(), 0, 0.0);
    }
    let marks = spread_evenly(&kept, SYSTEM_LANDMARKS);
    let l = marks.len();
    let rows: Vec<Vec<f64>> = (0..n).into_par_iter().map(|m| marks.iter().map(|&k| kernel(m, k)).collect()).collect();
    let kmm = nalgebra::DMatrix::from_fn(l, l, |i, j| 0.5 * (rows[marks[i]][j] + rows[marks[j]][i]));
    let trace: f64 = (0..l).map(|i| kmm[(i, i)]).sum::<f64>().max(1e-12);
    let eig = nalgebra::SymmetricEigen::new(kmm);
    let top = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut order: Vec<usize> = (0..l).filter(|&i| eig.eigenvalues[i] > 1e-9 * top.max(1e-30)).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]).then(a.cmp(&b)));
    order.truncate(most);
    let dim = order.len();
    let explained = order.iter().map(|&c| eig.eigenvalues[c]).sum::<f64>() / trace;
    let vectors: Vec<Vec<f64>> = order
        .iter()
        .map(|&c| {
            let mut v = sign_fixed(&eig.eigenvectors, c);
            let s = eig.eigenvalues[c].sqrt();
            v.iter_mut().for_each(|x| *x /= s);
            v
        })
        .collect();
    let mut out = vec![0.0; n * dim];
    out.par_chunks_mut(dim.max(1)).enumerate().for_each(|(m, row)| {
        for (c, v) in vectors.iter().enumerate() {
            row[c] = v.iter().zip(&rows[m]).map(|(a, b)| a * b).sum();
        }
    });
    (out, dim, explained)
}

/// Landmark MDS of the system's D (de Silva and Tenenbaum 2004): classical MDS on the
/// landmarks (double-centred squared D, top eigenpairs), every segment placed by its squared D
/// to the landmarks. With every segment a landmark this is classical MDS. Returns up to
/// [`MDS_DIM`] coordinate columns over all segments.
fn landmark_mds(db: &Database, allowed: &[bool]) -> Vec<Vec<f64>> {
    use rayon::prelude::*;
    let n = allowed.len();
    let kept: Vec<usize> = (0..n).filter(|&m| allowed[m]).collect();
    if kept.len() < 3 {
        return Vec::new();
    }
    let marks = spread_evenly(&kept, MDS_LANDMARKS);
    let l = marks.len();
    let measure = db.features().measure();
    let measure = measure.as_ref();
    // Squared D from every segment to every landmark.
    let d2: Vec<Vec<f64>> =
        (0..n).into_par_iter().map(|m| marks.iter().map(|&k| measure.dist(m, k).powi(2)).collect()).collect();
    let landmark_d2 = nalgebra::DMatrix::from_fn(l, l, |i, j| d2[marks[i]][j]);
    let col_mean: Vec<f64> = (0..l).map(|j| (0..l).map(|i| landmark_d2[(i, j)]).sum::<f64>() / l as f64).collect();
    let all_mean = col_mean.iter().sum::<f64>() / l as f64;
    let b =
        nalgebra::DMatrix::from_fn(l, l, |i, j| -0.5 * (landmark_d2[(i, j)] - col_mean[i] - col_mean[j] + all_mean));
    let eig = nalgebra::SymmetricEigen::new(b);
    let mut order: Vec<usize> = (0..l).filter(|&i| eig.eigenvalues[i] > 1e-9).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]).then(a.cmp(&b)));
    order.truncate(MDS_DIM);
    order
        .iter()
        .map(|&c| {
            let lambda = eig.eigenvalues[c];
            let v = sign_fixed(&eig.eigenvectors, c);
            // x = -1/2 v' (d2 - column means) / sqrt(lambda)
            (0..n)
                .map(|m| -0.5 * (0..l).map(|j| v[j] * (d2[m][j] - col_mean[j])).sum::<f64>() / lambda.sqrt())
                .collect()
        })
        .collect()
}

/// Landmarks: every one of `kept` up to `most`, else `most` or fewer spread evenly (every
/// k-th).
fn spread_evenly(kept: &[usize], most: usize) -> Vec<usize> {
    let stride = kept.len().div_ceil(most).max(1);
    kept.iter().copied().step_by(stride).collect()
}

/// Column `c` of `vectors`, sign-fixed: its largest entry positive (ties to the first).
fn sign_fixed(vectors: &nalgebra::DMatrix<f64>, c: usize) -> Vec<f64> {
    let mut v: Vec<f64> = vectors.column(c).iter().copied().collect();
    let big = v.iter().enumerate().fold(0, |b, (i, x)| if x.abs() > v[b].abs() { i } else { b });
    if v[big] < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
    v
}

/// z-scores of `values` over the allowed segments (0 where the column is constant there).
fn zscore(values: &[f64], allowed: &[bool]) -> Vec<f64> {
    let kept: Vec<f64> = values.iter().zip(allowed).filter(|(v, a)| **a && v.is_finite()).map(|(v, _)| *v).collect();
    let n = kept.len().max(1) as f64;
    let mean = kept.iter().sum::<f64>() / n;
    let sd = (kept.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    values.iter().map(|v| if sd > 1e-12 && v.is_finite() { (v - mean) / sd } else { 0.0 }).collect()
}

/// PCA of `columns` (`p x n`) over the allowed rows: the scores (`n x dim`), dim and the
/// share explained.
fn pca(columns: &[Vec<f64>], allowed: &[bool]) -> (Vec<f64>, usize, f64) {
    let p = columns.len();
    let n = allowed.len();
    let rows: Vec<usize> = (0..n).filter(|&m| allowed[m]).collect();
    let count = rows.len().max(1) as f64;
    let means: Vec<f64> = columns.iter().map(|c| rows.iter().map(|&m| c[m]).sum::<f64>() / count).collect();
    let mut cov = nalgebra::DMatrix::<f64>::zeros(p, p);
    for a in 0..p {
        for b in a..p {
            let v = rows.iter().map(|&m| (columns[a][m] - means[a]) * (columns[b][m] - means[b])).sum::<f64>() / count;
            cov[(a, b)] = v;
            cov[(b, a)] = v;
        }
    }
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]).then(a.cmp(&b)));
    let total: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum::<f64>().max(1e-12);
    let mut dim = 0;
    let mut kept = 0.0;
    while dim < order.len().min(MAX_DIM) && (dim < MIN_DIM || kept / total < EXPLAINED) {
        kept += eig.eigenvalues[order[dim]].max(0.0);
        dim += 1;
    }
    let mut scores = vec![0.0; n * dim];
    for (j, &c) in order[..dim].iter().enumerate() {
        let v = sign_fixed(&eig.eigenvectors, c);
        for m in 0..n {
            scores[m * dim + j] = (0..p).map(|i| (columns[i][m] - means[i]) * v[i]).sum();
        }
    }
    (scores, dim, kept / total)
}

/// The bank of a database, built once per process (keyed by its content key).
pub fn bank_for(db: &Database, allowed: &[bool]) -> Result<Arc<FeatureBank>, super::SearchError> {
    static CACHE: OnceLock<Mutex<HashMap<(String, u64), Arc<FeatureBank>>>> = OnceLock::new();
    let key =
        (db.key.clone(), crate::util::fnv1a(&allowed.iter().map(|a| if *a { '1' } else { '0' }).collect::<String>()));
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(b) = cache.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
        return Ok(b.clone());
    }
    let map = db.joint_map.clone().unwrap_or_default();
    let taste = TasteTable::compute(db, &map)?;
    let bank = Arc::new(FeatureBank::build(db, &taste, allowed));
    cache.lock().unwrap_or_else(|p| p.into_inner()).insert(key, bank.clone());
    Ok(bank)
}

/// z-scores of every value over all of them (0 for a constant column).
pub fn zscore_all(values: &[f64]) -> Vec<f64> {
    zscore(values, &vec![true; values.len()])
}
