//! Connectivity of segments, S_seg = S_pose + S_move (paper Eq. 4 and 5; Shiratori et al. 2006),
//! between the last frame i of segment A and the first frame j of segment B:
//!
//! - `S_pose = sum_l beta_l * h(v_l(i)) . h(v_l(j))`
//! - `S_move = sum_l beta_l * g[h(v_l(j) - v_l(i)) . h(v_l'(i))] * g[h(v_l(j) - v_l(i)) . h(v_l'(j))]`
//!
//! with v_l the link vector in the facing-normalised root frame, v_l' its velocity (a finite
//! difference inside each segment), h(a) = a/|a| (0 for a zero vector), g[x] = max(x, 0), and a
//! link whose pose change is below epsilon counting 1 in S_move. S_seg lies in [-1, 2].
//!
//! The table is computed in tiles of rows in parallel ([`s_seg_rows`]): a block of the start
//! states stays in cache while every row of the tile runs over it, so each start state is read
//! from memory once per tile of [`TILE_ROWS`] rows instead of once per row (at 100,000 segments
//! the start states are 57.6 MB, and one pass per row made the stage memory-bound). The inner
//! loop over B is laid out as structure-of-arrays so that it vectorises, at the widest SIMD the
//! machine has (AVX2 where present, chosen at run time). Every pair's value comes from the same
//! operations in the same order as the one-row reference [`s_seg_row`], whatever the tile, the
//! block or the vector width (no fused multiply-add, no reassociation), so the table is
//! bit-identical to it; tiles are independent, so nothing depends on the thread count.

use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::util::pod::PodVec;

/// Link states of many segment boundaries, structure-of-arrays: value of link `l` for segment
/// `s` at index `l * n + s`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LinkStates {
    pub n: usize,
    pub beta: Vec<f32>,
    /// h(v): unit link vectors.
    pub ux: PodVec<f32>,
    pub uy: PodVec<f32>,
    pub uz: PodVec<f32>,
    /// v: link vectors, metres.
    pub vx: PodVec<f32>,
    pub vy: PodVec<f32>,
    pub vz: PodVec<f32>,
    /// h(v'): unit link velocities (0 where the link is still).
    pub wx: PodVec<f32>,
    pub wy: PodVec<f32>,
    pub wz: PodVec<f32>,
}

fn unit(v: Vec3) -> Vec3 {
    let l = v.length();
    if l > 1e-9 { v / l } else { Vec3::ZERO }
}

impl LinkStates {
    pub fn new(n: usize, beta: Vec<f32>) -> LinkStates {
        let size = n * beta.len();
        let z = || PodVec(vec![0.0f32; size]);
        LinkStates { n, beta, ux: z(), uy: z(), uz: z(), vx: z(), vy: z(), vz: z(), wx: z(), wy: z(), wz: z() }
    }

    pub fn links(&self) -> usize {
        self.beta.len()
    }

    /// Sets segment `s` from its link vectors and link velocities.
    pub fn set(&mut self, s: usize, v: &[Vec3], vel: &[Vec3]) {
        for l in 0..self.links() {
            let i = l * self.n + s;
            let u = unit(v[l]);
            let w = unit(vel[l]);
            self.ux[i] = u.x;
            self.uy[i] = u.y;
            self.uz[i] = u.z;
            self.vx[i] = v[l].x;
            self.vy[i] = v[l].y;
            self.vz[i] = v[l].z;
            self.wx[i] = w.x;
            self.wy[i] = w.y;
            self.wz[i] = w.z;
        }
    }

    /// Link vector and unit velocity of segment `s`, link `l`.
    pub fn get(&self, s: usize, l: usize) -> (Vec3, Vec3) {
        let i = l * self.n + s;
        (Vec3::new(self.vx[i], self.vy[i], self.vz[i]), Vec3::new(self.wx[i], self.wy[i], self.wz[i]))
    }

    /// A copy holding only the segments in `keep`, in that order.
    pub fn select(&self, keep: &[usize]) -> LinkStates {
        let mut out = LinkStates::new(keep.len(), self.beta.clone());
        for l in 0..self.links() {
            for (k, &s) in keep.iter().enumerate() {
                let (i, o) = (l * self.n + s, l * out.n + k);
                out.ux[o] = self.ux[i];
                out.uy[o] = self.uy[i];
                out.uz[o] = self.uz[i];
                out.vx[o] = self.vx[i];
                out.vy[o] = self.vy[i];
                out.vz[o] = self.vz[i];
                out.wx[o] = self.wx[i];
                out.wy[o] = self.wy[i];
                out.wz[o] = self.wz[i];
            }
        }
        out
    }
}

/// S_pose and S_move of one pair (the scalar reference the row kernel is tested against).
pub fn s_pose_move(ends: &LinkStates, a: usize, starts: &LinkStates, b: usize, eps: f32) -> (f32, f32) {
    let mut pose = 0.0f32;
    let mut mv = 0.0f32;
    for l in 0..ends.links() {
        let ia = l * ends.n + a;
        let ib = l * starts.n + b;
        let beta = ends.beta[l];
        pose += beta * (ends.ux[ia] * starts.ux[ib] + ends.uy[ia] * starts.uy[ib] + ends.uz[ia] * starts.uz[ib]);
        let d = Vec3::new(starts.vx[ib] - ends.vx[ia], starts.vy[ib] - ends.vy[ia], starts.vz[ib] - ends.vz[ia]);
        let len = d.length();
        if len < eps {
            mv += beta;
        } else {
            let h = d / len;
            let ga = (h.x * ends.wx[ia] + h.y * ends.wy[ia] + h.z * ends.wz[ia]).max(0.0);
            let gb = (h.x * starts.wx[ib] + h.y * starts.wy[ib] + h.z * starts.wz[ib]).max(0.0);
            mv += beta * ga * gb;
        }
    }
    (pose, mv)
}

/// S_seg of one pair.
pub fn s_seg_pair(ends: &LinkStates, a: usize, starts: &LinkStates, b: usize, eps: f32) -> f32 {
    let (p, m) = s_pose_move(ends, a, starts, b, eps);
    p + m
}

/// One row of the table: S_seg(a -> b) for every b, written into `out` (length `starts.n`).
/// `mv` is a scratch row of the same length. The plain one-row loop, kept as the reference the
/// tiled kernel [`s_seg_rows`] (which the tables use) is tested against bit for bit; its inner
/// loop is the same on purpose.
pub fn s_seg_row(ends: &LinkStates, a: usize, starts: &LinkStates, eps: f32, out: &mut [f32], mv: &mut [f32]) {
    let n = starts.n;
    out[..n].fill(0.0);
    mv[..n].fill(0.0);
    let eps2 = eps * eps;
    for l in 0..ends.links() {
        let ia = l * ends.n + a;
        let beta = ends.beta[l];
        let (aux, auy, auz) = (ends.ux[ia] * beta, ends.uy[ia] * beta, ends.uz[ia] * beta);
        let (avx, avy, avz) = (ends.vx[ia], ends.vy[ia], ends.vz[ia]);
        let (awx, awy, awz) = (ends.wx[ia], ends.wy[ia], ends.wz[ia]);
        let r = l * n..(l + 1) * n;
        let (ux, uy, uz) = (&starts.ux[r.clone()], &starts.uy[r.clone()], &starts.uz[r.clone()]);
        let (vx, vy, vz) = (&starts.vx[r.clone()], &starts.vy[r.clone()], &starts.vz[r.clone()]);
        let (wx, wy, wz) = (&starts.wx[r.clone()], &starts.wy[r.clone()], &starts.wz[r]);
        for b in 0..n {
            out[b] += aux * ux[b] + auy * uy[b] + auz * uz[b];
            let dx = vx[b] - avx;
            let dy = vy[b] - avy;
            let dz = vz[b] - avz;
            let d2 = dx * dx + dy * dy + dz * dz;
            let inv = 1.0 / d2.max(1e-30).sqrt();
            let ga = ((dx * awx + dy * awy + dz * awz) * inv).max(0.0);
            let gb = ((dx * wx[b] + dy * wy[b] + dz * wz[b]) * inv).max(0.0);
            mv[b] += if d2 < eps2 { beta } else { beta * ga * gb };
        }
    }
    for b in 0..n {
        out[b] += mv[b];
    }
}

/// Rows per tile of [`s_seg_rows`].
pub const TILE_ROWS: usize = 16;
/// Start states per block: 9 arrays x 16 links x 1024 x 4 bytes = 590 KB, inside a core's L2
/// beside the tile's 2 x 16 x 1024 partial sums (128 KB).
pub const BLOCK_COLS: usize = 1024;

/// Rows `first..first + rows` of the table, row-major into `out` (`rows * starts.n` values);
/// `mv` is scratch of the same length. Bit-identical to [`s_seg_row`] for each row.
pub fn s_seg_rows(
    ends: &LinkStates,
    first: usize,
    rows: usize,
    starts: &LinkStates,
    eps: f32,
    out: &mut [f32],
    mv: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            unsafe { s_seg_rows_avx512(ends, first, rows, starts, eps, out, mv) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above); the function only enables it for
            // the same safe code.
            unsafe { s_seg_rows_avx2(ends, first, rows, starts, eps, out, mv) };
            return;
        }
    }
    s_seg_rows_portable(ends, first, rows, starts, eps, out, mv)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn s_seg_rows_avx512(
    ends: &LinkStates,
    first: usize,
    rows: usize,
    starts: &LinkStates,
    eps: f32,
    out: &mut [f32],
    mv: &mut [f32],
) {
    s_seg_rows_portable(ends, first, rows, starts, eps, out, mv)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn s_seg_rows_avx2(
    ends: &LinkStates,
    first: usize,
    rows: usize,
    starts: &LinkStates,
    eps: f32,
    out: &mut [f32],
    mv: &mut [f32],
) {
    s_seg_rows_portable(ends, first, rows, starts, eps, out, mv)
}

#[inline(always)]
fn s_seg_rows_portable(
    ends: &LinkStates,
    first: usize,
    rows: usize,
    starts: &LinkStates,
    eps: f32,
    out: &mut [f32],
    mv: &mut [f32],
) {
    let n = starts.n;
    let out = &mut out[..rows * n];
    let mv = &mut mv[..rows * n];
    out.fill(0.0);
    mv.fill(0.0);
    let eps2 = eps * eps;
    let mut b0 = 0;
    while b0 < n {
        let b1 = (b0 + BLOCK_COLS).min(n);
        for l in 0..ends.links() {
            let beta = ends.beta[l];
            let r = l * n + b0..l * n + b1;
            let (ux, uy, uz) = (&starts.ux[r.clone()], &starts.uy[r.clone()], &starts.uz[r.clone()]);
            let (vx, vy, vz) = (&starts.vx[r.clone()], &starts.vy[r.clone()], &starts.vz[r.clone()]);
            let (wx, wy, wz) = (&starts.wx[r.clone()], &starts.wy[r.clone()], &starts.wz[r]);
            for row in 0..rows {
                let ia = l * ends.n + first + row;
                let (aux, auy, auz) = (ends.ux[ia] * beta, ends.uy[ia] * beta, ends.uz[ia] * beta);
                let (avx, avy, avz) = (ends.vx[ia], ends.vy[ia], ends.vz[ia]);
                let (awx, awy, awz) = (ends.wx[ia], ends.wy[ia], ends.wz[ia]);
                let o = &mut out[row * n + b0..row * n + b1];
                let m = &mut mv[row * n + b0..row * n + b1];
                for b in 0..b1 - b0 {
                    o[b] += aux * ux[b] + auy * uy[b] + auz * uz[b];
                    let dx = vx[b] - avx;
                    let dy = vy[b] - avy;
                    let dz = vz[b] - avz;
                    let d2 = dx * dx + dy * dy + dz * dz;
                    let inv = 1.0 / d2.max(1e-30).sqrt();
                    let ga = ((dx * awx + dy * awy + dz * awz) * inv).max(0.0);
                    let gb = ((dx * wx[b] + dy * wy[b] + dz * wz[b]) * inv).max(0.0);
                    m[b] += if d2 < eps2 { beta } else { beta * ga * gb };
                }
            }
        }
        b0 = b1;
    }
    for (o, m) in out.iter_mut().zip(mv.iter()) {
        *o += *m;
    }
}

/// The connectivity table: every pair, or the top k of each row.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Connectivity {
    /// `n x n`, row a = S_seg(a -> *).
    Dense { n: usize, values: PodVec<f32> },
    /// For each row, the k best columns (descending S_seg, ties by column).
    Sparse { n: usize, k: usize, index: PodVec<u32>, values: PodVec<f32> },
}

impl Connectivity {
    pub fn dense(ends: &LinkStates, starts: &LinkStates, eps: f32) -> Connectivity {
        let n = ends.n;
        let m = starts.n;
        let mut values = vec![0.0f32; n * m];
        values.par_chunks_mut((TILE_ROWS * m).max(1)).enumerate().for_each_init(
            || vec![0.0f32; TILE_ROWS * m],
            |mv, (t, tile)| s_seg_rows(ends, t * TILE_ROWS, tile.len() / m.max(1), starts, eps, tile, mv),
        );
        Connectivity::Dense { n, values: PodVec(values) }
    }

    pub fn sparse(ends: &LinkStates, starts: &LinkStates, k: usize, eps: f32) -> Connectivity {
        let n = ends.n;
        let m = starts.n;
        let k = k.min(m).max(1);
        let tiles: Vec<(Vec<u32>, Vec<f32>)> = (0..n.div_ceil(TILE_ROWS))
            .into_par_iter()
            .map_init(
                || (vec![0.0f32; TILE_ROWS * m], vec![0.0f32; TILE_ROWS * m], Vec::<u32>::with_capacity(m)),
                |(rows, mv, idx), t| {
                    let first = t * TILE_ROWS;
                    let count = TILE_ROWS.min(n - first);
                    s_seg_rows(ends, first, count, starts, eps, rows, mv);
                    let mut index = Vec::with_capacity(count * k);
                    let mut values = Vec::with_capacity(count * k);
                    for r in 0..count {
                        let (i, v) = top_k(&rows[r * m..(r + 1) * m], k, idx);
                        index.extend(i);
                        values.extend(v);
                    }
                    (index, values)
                },
            )
            .collect();
        let mut index = Vec::with_capacity(n * k);
        let mut values = Vec::with_capacity(n * k);
        for (i, v) in tiles {
            index.extend(i);
            values.extend(v);
        }
        Connectivity::Sparse { n, k, index: PodVec(index), values: PodVec(values) }
    }

    pub fn len(&self) -> usize {
        match self {
            Connectivity::Dense { n, .. } | Connectivity::Sparse { n, .. } => *n,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn is_dense(&self) -> bool {
        matches!(self, Connectivity::Dense { .. })
    }

    /// S_seg(a -> b) if stored.
    pub fn get(&self, a: usize, b: usize) -> Option<f32> {
        match self {
            Connectivity::Dense { n, values } => Some(values[a * n + b]),
            Connectivity::Sparse { k, index, values, .. } => {
                let r = a * k..(a + 1) * k;
                index[r.clone()].iter().position(|&c| c as usize == b).map(|p| values[r.start + p])
            }
        }
    }

    /// The stored entries of row `a`: all columns (dense) or the top k (sparse).
    pub fn row(&self, a: usize) -> Vec<(usize, f32)> {
        match self {
            Connectivity::Dense { n, values } => (0..*n).map(|b| (b, values[a * n + b])).collect(),
            Connectivity::Sparse { k, index, values, .. } => {
                (a * k..(a + 1) * k).map(|i| (index[i] as usize, values[i])).collect()
            }
        }
    }
}

/// The k largest entries of `row` (descending, ties by index).
fn top_k(row: &[f32], k: usize, idx: &mut Vec<u32>) -> (Vec<u32>, Vec<f32>) {
    idx.clear();
    idx.extend(0..row.len() as u32);
    let cmp = |a: &u32, b: &u32| row[*b as usize].total_cmp(&row[*a as usize]).then(a.cmp(b));
    if k < idx.len() {
        idx.select_nth_unstable_by(k - 1, cmp);
        idx.truncate(k);
    }
    idx.sort_by(cmp);
    let vals = idx.iter().map(|&i| row[i as usize]).collect();
    (idx.clone(), vals)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_states(n: usize, links: usize, seed: u64) -> LinkStates {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        // Uneven link weights summing to 1 (equal ones are powers of two for 16 links, and
        // would hide a change in the order of the products).
        let total = (links * (links + 1) / 2) as f32;
        let mut s = LinkStates::new(n, (1..=links).map(|l| l as f32 / total).collect());
        for k in 0..n {
            let v: Vec<Vec3> = (0..links)
                .map(|_| {
                    Vec3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3))
                })
                .collect();
            let w: Vec<Vec3> = (0..links)
                .map(|_| {
                    Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                })
                .collect();
            s.set(k, &v, &w);
        }
        s
    }

    #[test]
    fn row_kernel_matches_the_scalar_definition() {
        let ends = random_states(37, 5, 1);
        let starts = random_states(37, 5, 2);
        let table = Connectivity::dense(&ends, &starts, 1e-3);
        for a in 0..37 {
            for b in 0..37 {
                let want = s_seg_pair(&ends, a, &starts, b, 1e-3);
                let got = table.get(a, b).unwrap();
                assert!((want - got).abs() < 1e-5, "{a} {b}: {want} {got}");
                assert!((-1.0 - 1e-5..=2.0 + 1e-5).contains(&got));
            }
        }
    }

    #[test]
    fn identical_pose_in_motion_scores_two() {
        // The same pose moving on: pose change along the velocity on both sides.
        let mut ends = LinkStates::new(1, vec![0.5, 0.5]);
        let mut starts = LinkStates::new(1, vec![0.5, 0.5]);
        let v = [Vec3::new(0.0, 0.3, 0.0), Vec3::new(0.2, 0.0, 0.0)];
        let vel = [Vec3::new(0.01, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.01)];
        ends.set(0, &v, &vel);
        let v2 = [v[0] + vel[0], v[1] + vel[1]];
        starts.set(0, &v2, &vel);
        let s = s_seg_pair(&ends, 0, &starts, 0, 1e-4);
        assert!(s > 1.99, "{s}");
        // A pose change against the motion scores no S_move.
        let v3 = [v[0] - vel[0], v[1] - vel[1]];
        starts.set(0, &v3, &vel);
        let (_, m) = s_pose_move(&ends, 0, &starts, 0, 1e-4);
        assert!(m.abs() < 1e-6, "{m}");
    }

    /// The tiled, blocked and (where the CPU has it) AVX2 kernel against the one-row reference,
    /// bit for bit, on sizes that are not multiples of the tile or the block: every value of
    /// the dense table, and every index and value of the top-k lists.
    #[test]
    fn blocked_tables_are_bit_identical_to_the_row_reference() {
        let (n, m, links, k) = (2 * TILE_ROWS + 5, 3 * BLOCK_COLS + 77, 16, 64);
        let ends = random_states(n, links, 5);
        let mut starts = random_states(m, links, 6);
        // Some pose changes below epsilon, where S_move counts 1.
        for b in (0..m).step_by(97) {
            let (v, w) = (0..links).map(|l| ends.get(b % n, l)).unzip::<_, _, Vec<Vec3>, Vec<Vec3>>();
            starts.set(b, &v, &w);
        }
        let eps = 1e-3;
        let dense = Connectivity::dense(&ends, &starts, eps);
        let sparse = Connectivity::sparse(&ends, &starts, k, eps);
        let (mut row, mut mv, mut idx) = (vec![0.0f32; m], vec![0.0f32; m], Vec::new());
        let Connectivity::Dense { values, .. } = &dense else { panic!("dense") };
        for a in 0..n {
            s_seg_row(&ends, a, &starts, eps, &mut row, &mut mv);
            let got = &values[a * m..(a + 1) * m];
            assert!(got.iter().zip(&row).all(|(x, y)| x.to_bits() == y.to_bits()), "row {a} differs");
            let (want_i, want_v) = top_k(&row, k, &mut idx);
            let got_row = sparse.row(a);
            assert_eq!(got_row.iter().map(|r| r.0 as u32).collect::<Vec<_>>(), want_i, "row {a}: top-k indices");
            assert!(got_row.iter().zip(&want_v).all(|(g, w)| g.1.to_bits() == w.to_bits()), "row {a}: top-k values");
        }
        assert!(values.iter().any(|&v| v > 1.9), "no near-identical pairs: the epsilon branch was not reached");
    }

    #[test]
    fn sparse_keeps_the_top_of_each_row() {
        let ends = random_states(50, 4, 3);
        let starts = random_states(50, 4, 4);
        let dense = Connectivity::dense(&ends, &starts, 1e-3);
        let sparse = Connectivity::sparse(&ends, &starts, 7, 1e-3);
        for a in 0..50 {
            let mut row: Vec<(usize, f32)> = dense.row(a);
            row.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
            let top: Vec<usize> = row.iter().take(7).map(|r| r.0).collect();
            let got: Vec<usize> = sparse.row(a).iter().map(|r| r.0).collect();
            assert_eq!(top, got);
        }
    }
}
