//! A short report on a database's features: the distribution of S_seg, the rank of each
//! segment's true successor, and D between roles.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A histogram over fixed-width bins.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn new(lo: f64, hi: f64, bins: usize, values: impl Iterator<Item = f64>) -> Histogram {
        let mut counts = vec![0u64; bins.max(1)];
        let w = (hi - lo) / counts.len() as f64;
        for v in values {
            if v.is_finite() {
                let i = (((v - lo) / w).floor().max(0.0) as usize).min(counts.len() - 1);
                counts[i] += 1;
            }
        }
        Histogram { lo, hi, counts }
    }
}

/// Summary statistics of a set of values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
}

impl Stats {
    pub fn of(v: &[f64]) -> Stats {
        Stats {
            n: v.len(),
            mean: crate::util::mean(v).unwrap_or(f64::NAN),
            median: crate::util::median(v).unwrap_or(f64::NAN),
            std: crate::util::std_dev(v),
        }
    }
}

/// The `db inspect` report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InspectReport {
    pub name: String,
    pub takes: usize,
    pub segments: usize,
    pub feature_joints: usize,
    pub links: usize,
    pub measure: String,
    pub eigen_k: usize,
    pub eigen_explained: f64,
    pub connectivity: String,
    /// S_seg over all stored pairs (a != b).
    pub s_seg: Stats,
    pub s_seg_histogram: Histogram,
    /// For each segment with a true successor in its take: the rank of that successor's S_seg
    /// among all segments (1 = best); the median over segments.
    pub successor_median_rank: f64,
    pub successor_ranks: Stats,
    pub successors: usize,
    /// Share of true successors ranked in the top 5.
    pub successor_top5: f64,
    /// D between segments of different roles and of the same role.
    pub d_between_roles: Option<Stats>,
    pub d_within_role: Option<Stats>,
    /// The feedback space the settings chose (`eigen` or `kinetic`).
    pub feedback_space: String,
    /// Spearman rank correlation, over segment pairs, between cos01 in the chosen feedback
    /// space and Sim (METHOD.md section 4 asks for at least 0.8).
    pub feedback_sim_spearman: f64,
    /// The same for every feedback space there is, by name: `eigen` (weighted projectors),
    /// `kinetic`, and `eigen_signed_zscored` (the vectors used before 2026-12-15).
    pub feedback_sim_spearman_by_space: BTreeMap<String, f64>,
    /// Pairs the correlations were computed over (every pair up to 2,000,000, else an even
    /// stride through them).
    pub feedback_sim_pairs: usize,
    /// Segments flagged as capture glitches ([`crate::motion::quality`]), with take, frames in
    /// the file's own numbering, reason and score.
    pub glitch_segments: Vec<crate::motion::quality::Glitch>,
    /// The thresholds the database's own distribution gave (jitter ratio, jump m/s), the
    /// modified z they stand for, and whether flagged segments are excluded.
    pub glitch_jitter_threshold: f64,
    pub glitch_jump_threshold: f64,
    pub glitch_robust_z: f64,
    pub exclude_glitches: bool,
    /// The median jitter ratio over all segments (smooth motion: near 1).
    pub jitter_median: f64,
}

/// Most segment pairs the feedback correlation visits.
const FEEDBACK_PAIRS: usize = 2_000_000;

/// Spearman correlations between cos01 in each feedback space and Sim, and the pair count.
pub fn feedback_agreement(t: &crate::features::FeatureTables) -> (BTreeMap<String, f64>, usize) {
    use rayon::prelude::*;
    let n = t.eigen.len();
    let total = n * n.saturating_sub(1) / 2;
    let step = total.div_ceil(FEEDBACK_PAIRS).max(1);
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))).step_by(step).collect();
    let measure = t.measure();
    let sim: Vec<f64> = pairs.par_iter().map(|&(a, b)| measure.sim(a, b)).collect();
    let eig: Vec<f64> = pairs
        .par_iter()
        .map(|&(a, b)| {
            crate::features::cos01_of(
                t.eigen.projector_kernel(a, b),
                t.eigen.projector_kernel(a, a),
                t.eigen.projector_kernel(b, b),
            )
        })
        .collect();
    let k = &t.kinetic;
    let kin: Vec<f64> =
        pairs.par_iter().map(|&(a, b)| crate::features::cos01_of(k.dot(a, b), k.dot(a, a), k.dot(b, b))).collect();
    let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(&p, &q)| p as f64 * q as f64).sum::<f64>();
    let (old, d) = t.eigen.signed_zscored_vectors();
    let row = |s: usize| &old[s * d..(s + 1) * d];
    let signed: Vec<f64> = pairs
        .par_iter()
        .map(|&(a, b)| crate::features::cos01_of(dot(row(a), row(b)), dot(row(a), row(a)), dot(row(b), row(b))))
        .collect();
    let spear = |x: &[f64]| crate::util::stats::spearman(x, &sim);
    let out = BTreeMap::from([
        ("eigen".to_string(), spear(&eig)),
        ("kinetic".to_string(), spear(&kin)),
        ("eigen_signed_zscored".to_string(), spear(&signed)),
    ]);
    (out, pairs.len())
}

/// Builds the report.
pub fn inspect(db: &crate::features::Database) -> InspectReport {
    let t = db.features();
    let n = db.segments.len();
    let mut all = Vec::new();
    for a in 0..n {
        for (b, v) in t.connectivity.row(a) {
            if a != b {
                all.push(v as f64);
            }
        }
    }
    let mut ranks = Vec::new();
    for a in 0..n {
        if let Some(succ) = db.true_successor(a) {
            let target = t.s_seg(a, succ);
            // Rank among all segments (the successor itself included): 1 + how many beat it.
            let better = (0..n).filter(|&b| b != succ && t.s_seg(a, b) > target).count();
            ranks.push((better + 1) as f64);
        }
    }
    let measure = t.measure();
    let mut between = Vec::new();
    let mut within = Vec::new();
    let step = (n * n / 200_000).max(1);
    let mut k = 0usize;
    for a in 0..n {
        for b in a + 1..n {
            k += 1;
            if k % step != 0 {
                continue;
            }
            let (ra, rb) = (db.segment_take(a).role(), db.segment_take(b).role());
            if let (Some(ra), Some(rb)) = (ra, rb) {
                let d = measure.dist(a, b);
                if ra == rb { within.push(d) } else { between.push(d) }
            }
        }
    }
    let (by_space, pairs) = feedback_agreement(t);
    let space = match t.settings.feedback_space {
        crate::features::FeedbackSpace::Eigen => "eigen",
        crate::features::FeedbackSpace::Kinetic => "kinetic",
    };
    let q = &db.quality;
    let jitter: Vec<f64> = q.scores.iter().map(|x| x.jitter).collect();
    InspectReport {
        glitch_segments: q.glitches.clone(),
        glitch_jitter_threshold: q.jitter_threshold,
        glitch_jump_threshold: q.jump_threshold,
        glitch_robust_z: q.settings.robust_z,
        exclude_glitches: q.settings.exclude_glitches,
        jitter_median: crate::util::median(&jitter).unwrap_or(f64::NAN),
        feedback_space: space.to_string(),
        feedback_sim_spearman: by_space.get(space).copied().unwrap_or(f64::NAN),
        feedback_sim_spearman_by_space: by_space,
        feedback_sim_pairs: pairs,
        name: db.name.clone(),
        takes: db.takes.len(),
        segments: n,
        feature_joints: t.feature_joints.len(),
        links: t.links.len(),
        measure: measure.name().to_string(),
        eigen_k: t.eigen.k,
        eigen_explained: t.eigen.explained,
        connectivity: if t.connectivity.is_dense() {
            "dense".into()
        } else {
            format!("sparse top-{}", t.settings.sparse_k)
        },
        s_seg: Stats::of(&all),
        s_seg_histogram: Histogram::new(-1.0, 2.0, 30, all.iter().copied()),
        successor_median_rank: crate::util::median(&ranks).unwrap_or(f64::NAN),
        successor_top5: if ranks.is_empty() {
            f64::NAN
        } else {
            ranks.iter().filter(|&&r| r <= 5.0).count() as f64 / ranks.len() as f64
        },
        successor_ranks: Stats::of(&ranks),
        successors: ranks.len(),
        d_between_roles: (!between.is_empty()).then(|| Stats::of(&between)),
        d_within_role: (!within.is_empty()).then(|| Stats::of(&within)),
    }
}

/// The report as text, with a bar chart of the S_seg histogram.
pub fn render_text(r: &InspectReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "database {}: {} takes, {} segments", r.name, r.takes, r.segments);
    let _ = writeln!(
        s,
        "capture glitches: {} of {} segments flagged ({:.1}%; {}), median jitter ratio {:.3}; thresholds \
            (modified z > {}): jitter ratio {:.3}, 1-frame joint speed {:.2} m/s",
        r.glitch_segments.len(),
        r.segments,
        100.0 * r.glitch_segments.len() as f64 / r.segments.max(1) as f64,
        if r.exclude_glitches {
            "excluded from candidates, synthesis and tastes"
        } else {
            "kept: exclude_glitches = false"
        },
        r.jitter_median,
        r.glitch_robust_z,
        r.glitch_jitter_threshold,
        r.glitch_jump_threshold
    );
    for g in &r.glitch_segments {
        let _ = writeln!(
            s,
            "  segment {:>5}  {}  frames {}-{}  {} {:.3} (z {:.1})",
            g.segment,
            g.file,
            g.start_frame,
            g.end_frame,
            g.reason.name(),
            g.score,
            g.robust_z
        );
    }
    let _ = writeln!(
        s,
        "features: {} joints, {} links, measure {}, top {} eigenpairs explain {:.1}% of the variance",
        r.feature_joints,
        r.links,
        r.measure,
        r.eigen_k,
        100.0 * r.eigen_explained
    );
    let _ = writeln!(
        s,
        "connectivity: {}; S_seg over {} pairs: mean {:.3}, median {:.3}, sd {:.3}",
        r.connectivity, r.s_seg.n, r.s_seg.mean, r.s_seg.median, r.s_seg.std
    );
    let max = r.s_seg_histogram.counts.iter().copied().max().unwrap_or(1).max(1);
    let w = (r.s_seg_histogram.hi - r.s_seg_histogram.lo) / r.s_seg_histogram.counts.len() as f64;
    for (i, &c) in r.s_seg_histogram.counts.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let lo = r.s_seg_histogram.lo + i as f64 * w;
        let bar = "#".repeat(((c as f64 / max as f64) * 50.0).ceil() as usize);
        let _ = writeln!(s, "  [{lo:>5.2}, {:>5.2}) {c:>7} {bar}", lo + w);
    }
    let _ = writeln!(
        s,
        "true successors: {} segments; median rank {:.1} (mean {:.1}); {:.0}% in the top 5",
        r.successors,
        r.successor_median_rank,
        r.successor_ranks.mean,
        100.0 * r.successor_top5
    );
    let others: Vec<String> = r
        .feedback_sim_spearman_by_space
        .iter()
        .filter(|(k, _)| **k != r.feedback_space)
        .map(|(k, v)| format!("{k} {v:.3}"))
        .collect();
    let _ = writeln!(
        s,
        "feedback space {}: Spearman of cos01 against Sim {:.3} over {} pairs ({})",
        r.feedback_space,
        r.feedback_sim_spearman,
        r.feedback_sim_pairs,
        others.join(", ")
    );
    if let (Some(b), Some(w)) = (&r.d_between_roles, &r.d_within_role) {
        let _ = writeln!(
            s,
            "D between roles: mean {:.3} (n {}); within a role: mean {:.3} (n {})",
            b.mean, b.n, w.mean, w.n
        );
    }
    s
}
