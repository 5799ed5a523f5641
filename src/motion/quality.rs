//! Capture quality of every segment: marker noise and teleports found, listed and (by default)
//! kept out of search, synthesis and the users' taste scores (METHOD.md section 7).
//!
//! Two scores per segment, each over the joints that move (alpha > 0: no fingers, no eyes):
//!
//! - **jitter**: for each joint, its mean speed from 1-frame differences over its mean speed
//!   from differences over `lag_s` (0.1 s, 6 frames at 60 fps), both plus a floor of
//!   `speed_floor_m_s` (0.05 m/s) so that a joint that hardly moves is not judged by its
//!   noise; the segment's score is the largest ratio over its joints. Smooth motion scores
//!   near 1 (a speed measured over a longer span can only be smaller by the path's curvature),
//!   marker noise, which reverses direction every frame, scores several times that: its
//!   1-frame speed is mostly noise that the 0.1 s difference averages away.
//! - **jump**: the largest 1-frame speed of any moving joint, m/s (a teleport: a marker swap
//!   or a lost marker snapping back).
//!
//! The threshold comes from the database's own distribution, never from a file: a segment is
//! flagged when the log of a score lies above the median of all segments' logs by more than
//! `robust_z` robust standard deviations (1.4826 x the median absolute deviation), Iglewicz and
//! Hoaglin's (1993) modified z-score with their outlier rule `z > 3.5`, one-sided. Logs, since
//! both scores are ratios or speeds (positive, skewed to the right). A flagged segment keeps
//! its place in the database (its id, its neighbours' successors); it is only excluded where
//! segments are chosen ([`crate::synthesis::allowed_segments`]) when `exclude_glitches` is on.

use serde::{Deserialize, Serialize};

/// What the scores read of a take (the database's [`super::database::Take`] lends it).
pub struct TakeFrames<'a> {
    /// Joint positions, frame-major (`frames * joints`), metres.
    pub positions: &'a [glam::Vec3],
    pub joints: usize,
    pub frames: usize,
    pub frame_time_s: f64,
    /// The file, and the frames trimmed off its start (so that a glitch names the file's own
    /// frame numbers).
    pub path: &'a str,
    pub trimmed_frames: usize,
}

/// What the scores read of a segment: its take and frames (in the take's numbering).
#[derive(Clone, Copy, Debug)]
pub struct SegmentFrames {
    pub take: usize,
    pub start_frame: usize,
    pub end_frame: usize,
}

/// `[database]`: what the database does with its segments beyond cutting them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatabaseSettings {
    /// Leave flagged segments out of candidates, synthesis (free bars) and the z-scoring of
    /// the simulated users' tastes. Default true; false keeps every segment (the behaviour
    /// before capture quality was measured).
    pub exclude_glitches: bool,
    /// The modified z-score (median and MAD of the log score over the database) above which
    /// a segment is flagged. Default 3.5 (Iglewicz and Hoaglin's outlier rule).
    pub robust_z: f64,
    /// The longer span of the jitter ratio, seconds. Default 0.1.
    pub lag_s: f64,
    /// Added to both speeds of the jitter ratio, m/s. Default 0.05.
    pub speed_floor_m_s: f64,
}

impl Default for DatabaseSettings {
    fn default() -> Self {
        Self { exclude_glitches: true, robust_z: 3.5, lag_s: 0.1, speed_floor_m_s: 0.05 }
    }
}

impl DatabaseSettings {
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if !(self.robust_z.is_finite() && self.robust_z > 0.0) {
            return Err(format!("database.robust_z must be a finite number > 0, got {}", self.robust_z).into());
        }
        if !(self.lag_s.is_finite() && (0.01..=1.0).contains(&self.lag_s)) {
            return Err(format!("database.lag_s must lie in [0.01, 1] s, got {}", self.lag_s).into());
        }
        if !(self.speed_floor_m_s.is_finite() && (0.0..=10.0).contains(&self.speed_floor_m_s)) {
            return Err(
                format!("database.speed_floor_m_s must lie in [0, 10] m/s, got {}", self.speed_floor_m_s).into()
            );
        }
        Ok(())
    }
}

/// Why a segment was flagged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GlitchReason {
    /// Marker noise: 1-frame speeds far above the speeds over `lag_s`.
    Jitter,
    /// A teleport: a 1-frame speed far above the database's.
    Jump,
}

impl GlitchReason {
    pub fn name(self) -> &'static str {
        match self {
            GlitchReason::Jitter => "jitter",
            GlitchReason::Jump => "jump",
        }
    }
}

/// The two scores of one segment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SegmentQuality {
    /// Largest per-joint ratio of 1-frame to `lag_s` speed (floors added).
    pub jitter: f64,
    /// Largest 1-frame joint speed, m/s.
    pub jump: f64,
}

/// A flagged segment, as `choreo db inspect` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Glitch {
    pub segment: usize,
    /// The take's file (as the database names it).
    pub file: String,
    /// The segment's frames in the file's own numbering (the manifest's trim added back),
    /// end exclusive.
    pub start_frame: usize,
    pub end_frame: usize,
    /// The score that crossed its threshold (the larger modified z of the two when both did).
    pub reason: GlitchReason,
    /// That score's raw value (a ratio for jitter, m/s for a jump) and its modified z.
    pub score: f64,
    pub robust_z: f64,
}

/// The quality of every segment and the flagged ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QualityReport {
    pub settings: DatabaseSettings,
    pub scores: Vec<SegmentQuality>,
    /// The thresholds the database's distribution gave (raw units).
    pub jitter_threshold: f64,
    pub jump_threshold: f64,
    pub glitches: Vec<Glitch>,
}

/// The scores of one segment of `take` (moving joints: `alpha[j] > 0`).
pub fn segment_quality(
    take: &TakeFrames,
    seg: &SegmentFrames,
    alpha: &[f64],
    settings: &DatabaseSettings,
) -> SegmentQuality {
    let joints = take.joints;
    let dt = take.frame_time_s.max(1e-9);
    let lag = ((settings.lag_s / dt).round() as usize).max(2);
    let (start, end) = (seg.start_frame, seg.end_frame.min(take.frames));
    let floor = settings.speed_floor_m_s;
    let mut q = SegmentQuality::default();
    if end <= start + 1 {
        return q;
    }
    let pos = |f: usize, j: usize| take.positions[f * joints + j];
    for j in (0..joints).filter(|&j| alpha.get(j).copied().unwrap_or(0.0) > 0.0) {
        let (mut s1, mut n1, mut max1) = (0.0f64, 0usize, 0.0f64);
        for f in start..end - 1 {
            let v = (pos(f + 1, j) - pos(f, j)).length() as f64 / dt;
            s1 += v;
            n1 += 1;
            max1 = max1.max(v);
        }
        q.jump = q.jump.max(max1);
        // The longer span, inside the segment (shortened for a segment shorter than it).
        let lag = lag.min(end - start - 1);
        let (mut sk, mut nk) = (0.0f64, 0usize);
        for f in start..end - lag {
            sk += (pos(f + lag, j) - pos(f, j)).length() as f64 / (lag as f64 * dt);
            nk += 1;
        }
        if n1 > 0 && nk > 0 {
            let ratio = (s1 / n1 as f64 + floor) / (sk / nk as f64 + floor);
            if ratio.is_finite() {
                q.jitter = q.jitter.max(ratio);
            }
        }
    }
    q
}

/// The median and the robust sd (1.4826 MAD) of the logs of positive values.
fn log_median_sd(values: &[f64]) -> Option<(f64, f64)> {
    let logs: Vec<f64> = values.iter().filter(|v| **v > 0.0 && v.is_finite()).map(|v| v.ln()).collect();
    let median = crate::util::median(&logs)?;
    let dev: Vec<f64> = logs.iter().map(|l| (l - median).abs()).collect();
    let mad = crate::util::median(&dev)?;
    Some((median, 1.4826 * mad))
}

/// Scores every segment and flags the outliers of the database's own distribution.
pub fn assess(
    takes: &[TakeFrames],
    segments: &[SegmentFrames],
    alpha_of_take: impl Fn(usize) -> Vec<f64> + Sync,
    settings: &DatabaseSettings,
) -> QualityReport {
    use rayon::prelude::*;
    let alphas: Vec<Vec<f64>> = (0..takes.len()).map(&alpha_of_take).collect();
    let scores: Vec<SegmentQuality> =
        segments.par_iter().map(|s| segment_quality(&takes[s.take], s, &alphas[s.take], settings)).collect();
    let jitter: Vec<f64> = scores.iter().map(|q| q.jitter).collect();
    let jump: Vec<f64> = scores.iter().map(|q| q.jump).collect();
    let z = settings.robust_z;
    let threshold = |v: &[f64]| log_median_sd(v).map(|(m, sd)| (m, sd, (m + z * sd).exp()));
    let (tj, tm) = (threshold(&jitter), threshold(&jump));
    let modified_z = |x: f64, t: Option<(f64, f64, f64)>| match t {
        Some((m, sd, _)) if sd > 1e-12 && x > 0.0 => (x.ln() - m) / sd,
        _ => 0.0,
    };
    let mut glitches = Vec::new();
    for (s, q) in scores.iter().enumerate() {
        let (zj, zm) = (modified_z(q.jitter, tj), modified_z(q.jump, tm));
        if zj <= z && zm <= z {
            continue;
        }
        let (reason, score, robust_z) =
            if zj >= zm { (GlitchReason::Jitter, q.jitter, zj) } else { (GlitchReason::Jump, q.jump, zm) };
        let seg = &segments[s];
        let take = &takes[seg.take];
        glitches.push(Glitch {
            segment: s,
            file: take.path.to_string(),
            start_frame: seg.start_frame + take.trimmed_frames,
            end_frame: seg.end_frame + take.trimmed_frames,
            reason,
            score,
            robust_z,
        });
    }
    QualityReport {
        settings: settings.clone(),
        scores,
        jitter_threshold: tj.map_or(f64::INFINITY, |t| t.2),
        jump_threshold: tm.map_or(f64::INFINITY, |t| t.2),
        glitches,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_is_the_databases_own() {
        // 100 segments whose log scores spread evenly, one far out: only that one is past 3.5.
        let v: Vec<f64> = (0..100).map(|i| (0.01 * i as f64).exp()).chain([50.0]).collect();
        let (m, sd) = log_median_sd(&v).unwrap();
        assert!((m - 0.5).abs() < 0.02 && sd > 0.3 && sd < 0.45, "{m} {sd}");
        let far = v.iter().filter(|x| (x.ln() - m) / sd > 3.5).count();
        assert_eq!(far, 1);
    }
}
