//! Small statistics shared by the stages and the report: ranks, Spearman correlation,
//! quantiles and the seeded paired bootstrap.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::slice::ParallelSliceMut;

/// Ranks from 1 (smallest); tied values share their average rank. NaN sorts last.
pub fn ranks(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    // (value, index) pairs sorted in place: contiguous, and a total order with no equal keys,
    // so the unstable parallel sort gives the same order on any thread count (the search
    // ranks a pool at every greedy step).
    let mut order: Vec<(f64, usize)> = values.iter().copied().zip(0..).collect();
    order.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out = vec![0.0; n];
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && order[j + 1].0 == order[i].0 {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &(_, o) in &order[i..=j] {
            out[o] = rank;
        }
        i = j + 1;
    }
    out
}

/// Ranks `values` onto [0, 1] (the least 0, the largest 1, tied values sharing their average
/// rank; all 0 when they are all equal or fewer than two, as an absent term is): how the search
/// puts each term of Eq. 1 and 3 on one scale over the pool, so that rho and tau weigh terms
/// that spread alike (METHOD 4).
pub fn rank_unit(values: &mut [f64]) {
    let n = values.len();
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if n < 2 || hi <= lo {
        values.fill(0.0);
        return;
    }
    let r = ranks(values);
    for (v, r) in values.iter_mut().zip(r) {
        *v = (r - 1.0) / (n - 1) as f64;
    }
}

/// Stretches `values` onto [0, 1] by their least and largest (all 0 when they are equal): how
/// the search puts a preference term on the same footing as the music fit and D~.
pub fn stretch_unit(values: &mut [f64]) {
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let span = hi - lo;
    for v in values.iter_mut() {
        *v = if span > 1e-12 { (*v - lo) / span } else { 0.0 };
    }
}

/// Pearson correlation; NaN when either side is constant or there are fewer than 2 values.
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 2 {
        return f64::NAN;
    }
    let (mx, my) = (x[..n].iter().sum::<f64>() / n as f64, y[..n].iter().sum::<f64>() / n as f64);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (x[i] - mx, y[i] - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if sxx <= 0.0 || syy <= 0.0 { f64::NAN } else { sxy / (sxx * syy).sqrt() }
}

/// Spearman rank correlation (Pearson correlation of average ranks).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    pearson(&ranks(x), &ranks(y))
}

/// The q-quantile (0..1) by linear interpolation between order statistics (numpy's default);
/// NaN for an empty slice. `sorted` must be ascending.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let x = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

/// The q-quantile of unsorted values (NaN left out).
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    quantile_sorted(&v, q)
}

/// A mean with its 95 % percentile-bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
    pub n: usize,
}

impl Interval {
    /// Whether the interval lies wholly on one side of 0.
    pub fn excludes_zero(&self) -> bool {
        self.lo > 0.0 || self.hi < 0.0
    }
}

/// The mean of `values` with a 95 % percentile bootstrap interval from `draws` resamples (with
/// replacement, the same size), seeded: the same values and seed give the same bytes. For
/// paired differences pass the per-pair differences. An empty input gives NaNs and n = 0.
pub fn bootstrap_mean(values: &[f64], draws: usize, seed: u64) -> Interval {
    let n = values.len();
    if n == 0 {
        return Interval { mean: f64::NAN, lo: f64::NAN, hi: f64::NAN, n: 0 };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means = Vec::with_capacity(draws);
    for _ in 0..draws.max(1) {
        let mut s = 0.0;
        for _ in 0..n {
            s += values[rng.random_range(0..n)];
        }
        means.push(s / n as f64);
    }
    means.sort_by(f64::total_cmp);
    Interval { mean, lo: quantile_sorted(&means, 0.025), hi: quantile_sorted(&means, 0.975), n }
}

/// The mean of `values` with a 95 % percentile interval from a cluster bootstrap: each of
/// `draws` resamples draws as many clusters as there are, with replacement, and takes the mean
/// of every value in the clusters drawn (Cameron, Gelbach and Miller 2008; Field and Welsh
/// 2007). Values that share a cluster (`clusters[i]`, any ids) are resampled together, so the
/// interval reflects how many independent units there are, not how many values. One value per
/// cluster is [`bootstrap_mean`]'s resampling. Returns the interval and the cluster count.
pub fn cluster_bootstrap_mean(values: &[f64], clusters: &[u64], draws: usize, seed: u64) -> (Interval, usize) {
    let n = values.len();
    if n == 0 || clusters.len() != n {
        return (Interval { mean: f64::NAN, lo: f64::NAN, hi: f64::NAN, n: 0 }, 0);
    }
    let mut ids: Vec<u64> = clusters.to_vec();
    ids.sort_unstable();
    ids.dedup();
    // Per cluster: (sum, count), in id order.
    let mut sums = vec![(0.0f64, 0usize); ids.len()];
    for (v, c) in values.iter().zip(clusters) {
        let k = ids.binary_search(c).unwrap_or(0);
        sums[k].0 += v;
        sums[k].1 += 1;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let k = sums.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means = Vec::with_capacity(draws);
    for _ in 0..draws.max(1) {
        let (mut s, mut c) = (0.0, 0usize);
        for _ in 0..k {
            let (cs, cc) = sums[rng.random_range(0..k)];
            s += cs;
            c += cc;
        }
        means.push(s / c.max(1) as f64);
    }
    means.sort_by(f64::total_cmp);
    (Interval { mean, lo: quantile_sorted(&means, 0.025), hi: quantile_sorted(&means, 0.975), n }, k)
}

/// Least-squares slope of log(y) against log(x).
pub fn log_log_slope(points: &[(f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> =
        points.iter().filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite()).map(|(x, y)| (x.ln(), y.ln())).collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (p.iter().map(|q| q.0).sum::<f64>() / n, p.iter().map(|q| q.1).sum::<f64>() / n);
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    (sxx > 0.0).then(|| p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum::<f64>() / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_share_ties() {
        assert_eq!(ranks(&[3.0, 1.0, 2.0, 2.0]), vec![4.0, 1.0, 2.5, 2.5]);
    }

    #[test]
    fn spearman_of_monotone_and_reversed() {
        let x: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let y: Vec<f64> = x.iter().map(|v| v.powi(3) + 1.0).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        let r: Vec<f64> = x.iter().map(|v| -v.exp()).collect();
        assert!((spearman(&x, &r) + 1.0).abs() < 1e-12);
        // A known small case: d^2 = 2 over 5 items gives 1 - 6*2/(5*24) = 0.9.
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0, 5.0], &[2.0, 1.0, 3.0, 4.0, 5.0]) - 0.9).abs() < 1e-12);
    }

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&v, 0.0), 1.0);
        assert_eq!(quantile_sorted(&v, 0.5), 2.5);
        assert_eq!(quantile(&[4.0, f64::NAN, 1.0, 3.0, 2.0], 1.0), 4.0);
    }

    #[test]
    fn a_cluster_bootstrap_widens_when_sessions_are_duplicated() {
        // 40 independent differences; then each repeated 5 times in its own cluster.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let v: Vec<f64> = (0..40).map(|_| rng.random::<f64>() - 0.3).collect();
        let ids: Vec<u64> = (0..40).collect();
        let (one, k) = cluster_bootstrap_mean(&v, &ids, 4000, 9);
        assert_eq!(k, 40);
        let dup: Vec<f64> = v.iter().flat_map(|x| std::iter::repeat_n(*x, 5)).collect();
        let dup_ids: Vec<u64> = ids.iter().flat_map(|c| std::iter::repeat_n(*c, 5)).collect();
        let naive = bootstrap_mean(&dup, 4000, 9);
        let (clustered, k) = cluster_bootstrap_mean(&dup, &dup_ids, 4000, 9);
        assert_eq!(k, 40);
        let width = |i: &Interval| i.hi - i.lo;
        // Treating the copies as independent shrinks the interval by about sqrt(5); the
        // cluster bootstrap keeps the width of the 40 real units.
        assert!(width(&naive) < 0.6 * width(&one), "naive {naive:?} vs {one:?}");
        assert!((width(&clustered) / width(&one) - 1.0).abs() < 0.15, "clustered {clustered:?} vs {one:?}");
        assert!(width(&clustered) > 1.5 * width(&naive));
        assert!((clustered.mean - one.mean).abs() < 1e-12);
        assert_eq!(clustered, cluster_bootstrap_mean(&dup, &dup_ids, 4000, 9).0);
    }

    #[test]
    fn bootstrap_covers_the_mean_and_is_seeded() {
        let v: Vec<f64> = (0..100).map(|i| (i % 7) as f64 - 3.0).collect();
        let a = bootstrap_mean(&v, 2000, 5);
        assert!(a.lo < a.mean && a.mean < a.hi);
        assert_eq!(a, bootstrap_mean(&v, 2000, 5));
        // Roughly mean +- 1.96 sd / sqrt(n): sd 2.0 here, so a half-width near 0.39.
        let half = 0.5 * (a.hi - a.lo);
        assert!((0.3..0.5).contains(&half), "{half}");
        let shifted: Vec<f64> = v.iter().map(|x| x + 1.0).collect();
        assert!(bootstrap_mean(&shifted, 2000, 5).excludes_zero());
        assert!(!a.excludes_zero());
    }
}
