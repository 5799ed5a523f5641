//! The field's dance measures (METHOD.md section 6), each reported with what it was measured
//! on (fps, clip length, number of clips, reference set): published numbers are not comparable
//! without them.
//!
//! - Beat Align Score in both directions: music beats to the nearest motion beat (Bailando,
//!   Li et al. 2022) and motion beats to the nearest music beat (AIST++/FACT, Li et al. 2021);
//!   motion beats are local minima of the Gaussian-smoothed mean joint speed.
//! - Physical Foot Contact (EDGE, Tseng et al. 2023).
//! - Foot-skating ratio: frames where a foot is down yet slides.
//! - Kinetic (Onuma et al. 2008) and geometric (Mueller et al. 2005, relational) features per
//!   clip, with FID and Div against the database's own dances.

pub mod body;
pub mod evaluate;
pub mod fid;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use body::{BodyRoles, RoleNames};

/// Settings of the measures (`[metrics]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSettings {
    /// sigma of the Beat Align Score, seconds. Default 0.05 (3 frames at 60 fps, as published).
    pub bas_sigma_s: f64,
    /// Gaussian smoothing of the mean joint speed before finding motion beats, seconds.
    /// Default 0.083 (5 frames at 60 fps, Bailando's).
    pub motion_beat_smoothing_s: f64,
    /// A foot is down when it is within this height of the floor (the 5th percentile of the
    /// clip's foot heights), metres. Default 0.05.
    pub contact_height_m: f64,
    /// A foot that is down slides when its horizontal speed exceeds this, m/s. Default 0.5.
    pub skate_speed_m_s: f64,
    /// Clip length for feature distributions (FID, Div), seconds. Default 5.0.
    pub clip_s: f64,
    /// Joint names of the body roles geometric features and foot measures use.
    pub roles: RoleNames,
}

impl Default for MetricsSettings {
    fn default() -> Self {
        Self { bas_sigma_s: 0.05, motion_beat_smoothing_s: 5.0 / 60.0, contact_height_m: 0.05, skate_speed_m_s: 0.5, clip_s: 5.0, roles: RoleNames::default() }
    }
}

/// Motion beats: local minima of the smoothed mean joint speed, seconds from frame 0.
pub fn motion_beats(positions: &[Vec3], joints: usize, frame_time_s: f64, smoothing_s: f64) -> Vec<f64> {
    let frames = if joints == 0 { 0 } else { positions.len() / joints };
    if frames < 3 {
        return vec![];
    }
    let mut speed = vec![0.0f64; frames - 1];
    for f in 0..frames - 1 {
        let mut s = 0.0;
        for j in 0..joints {
            s += (positions[(f + 1) * joints + j] - positions[f * joints + j]).length() as f64;
        }
        speed[f] = s / joints as f64 / frame_time_s;
    }
    let s = crate::motion::beats::gaussian_smooth(&speed, smoothing_s / frame_time_s);
    (1..s.len() - 1).filter(|&i| s[i] < s[i - 1] && s[i] < s[i + 1]).map(|i| i as f64 * frame_time_s).collect()
}

/// Mean over `from` of exp(-d^2 / (2 sigma^2)), d = distance to the nearest time in `to`.
pub fn align_score(from: &[f64], to: &[f64], sigma_s: f64) -> f64 {
    if from.is_empty() || to.is_empty() {
        return 0.0;
    }
    let mut sorted = to.to_vec();
    sorted.sort_by(f64::total_cmp);
    let total: f64 = from
        .iter()
        .map(|&t| {
            let i = sorted.partition_point(|&x| x < t);
            let mut d = f64::INFINITY;
            if i < sorted.len() {
                d = d.min((sorted[i] - t).abs());
            }
            if i > 0 {
                d = d.min((t - sorted[i - 1]).abs());
            }
            (-d * d / (2.0 * sigma_s * sigma_s)).exp()
        })
        .sum();
    total / from.len() as f64
}

/// Beat alignment of a dance with its music, both directions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeatAlignment {
    /// Music beats to the nearest motion beat (Bailando's BAS).
    pub music_to_motion: f64,
    /// Motion beats to the nearest music beat (AIST++/FACT's Beat Align Score).
    pub motion_to_music: f64,
    pub sigma_s: f64,
    pub music_beats: usize,
    pub motion_beats: usize,
}

/// Beat Align Scores of a motion (positions from time `start_s` in music time) against music
/// beats (music time); music beats outside the motion's span are left out.
pub fn beat_alignment(positions: &[Vec3], joints: usize, frame_time_s: f64, start_s: f64, music_beats_s: &[f64], settings: &MetricsSettings) -> BeatAlignment {
    let frames = positions.len() / joints.max(1);
    let end_s = start_s + frames as f64 * frame_time_s;
    let mb: Vec<f64> = motion_beats(positions, joints, frame_time_s, settings.motion_beat_smoothing_s).iter().map(|t| t + start_s).collect();
    let music: Vec<f64> = music_beats_s.iter().copied().filter(|&t| t >= start_s && t < end_s).collect();
    BeatAlignment {
        music_to_motion: align_score(&music, &mb, settings.bas_sigma_s),
        motion_to_music: align_score(&mb, &music, settings.bas_sigma_s),
        sigma_s: settings.bas_sigma_s,
        music_beats: music.len(),
        motion_beats: mb.len(),
    }
}

/// EDGE's Physical Foot Contact score: mean over frames of
/// `min(v_left ankle, v_left foot) * min(v_right ankle, v_right foot) * a_root / max a_root`, with
/// v the horizontal foot displacement per frame and the root's upward acceleration clamped at 0.
/// Lower is better. Needs the ankle (or foot) and toe (or foot end) of each side.
pub fn physical_foot_contact(positions: &[Vec3], joints: usize, frame_time_s: f64, roles: &BodyRoles) -> Option<f64> {
    let frames = positions.len() / joints.max(1);
    if frames < 4 {
        return None;
    }
    let (la, lf, ra, rf) = (roles.l_ankle?, roles.l_toe?, roles.r_ankle?, roles.r_toe?);
    let dt = frame_time_s as f32;
    let p = |f: usize, j: usize| positions[f * joints + j];
    let mut root_a = Vec::with_capacity(frames - 2);
    for f in 0..frames - 2 {
        let v0 = (p(f + 1, 0) - p(f, 0)) / dt;
        let v1 = (p(f + 2, 0) - p(f + 1, 0)) / dt;
        let mut a = (v1 - v0) / dt;
        a.y = a.y.max(0.0);
        root_a.push(a.length() as f64);
    }
    let amax = root_a.iter().cloned().fold(0.0, f64::max);
    if amax <= 0.0 {
        return Some(0.0);
    }
    let hv = |f: usize, j: usize| {
        let d = p(f + 2, j) - p(f + 1, j);
        (d.x * d.x + d.z * d.z).sqrt() as f64
    };
    let total: f64 = (0..frames - 2).map(|f| hv(f, la).min(hv(f, lf)) * hv(f, ra).min(hv(f, rf)) * root_a[f] / amax).sum();
    Some(total / (frames - 2) as f64)
}

/// Fraction of foot-down frames in which the foot slides (see [`MetricsSettings`]).
pub fn foot_skating_ratio(positions: &[Vec3], joints: usize, frame_time_s: f64, roles: &BodyRoles, settings: &MetricsSettings) -> Option<f64> {
    let frames = positions.len() / joints.max(1);
    let feet: Vec<usize> = [roles.l_toe, roles.r_toe].into_iter().flatten().collect();
    if feet.is_empty() || frames < 3 {
        return None;
    }
    // The floor: a low percentile of foot heights (robust to a stray frame).
    let mut heights: Vec<f64> = feet.iter().flat_map(|&j| (0..frames).map(move |f| positions[f * joints + j].y as f64)).collect();
    let floor = percentile(&mut heights, 0.05) as f32;
    let mut down = 0usize;
    let mut sliding = 0usize;
    for &j in &feet {
        for f in 1..frames - 1 {
            let y = positions[f * joints + j].y;
            if (y - floor) as f64 <= settings.contact_height_m {
                down += 1;
                let d = positions[(f + 1) * joints + j] - positions[(f - 1) * joints + j];
                let v = ((d.x * d.x + d.z * d.z).sqrt() / (2.0 * frame_time_s as f32)) as f64;
                if v > settings.skate_speed_m_s {
                    sliding += 1;
                }
            }
        }
    }
    Some(if down == 0 { 0.0 } else { sliding as f64 / down as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn align_score_perfect_and_off() {
        let beats: Vec<f64> = (0..20).map(|i| i as f64 * 0.5).collect();
        assert!((align_score(&beats, &beats, 0.05) - 1.0).abs() < 1e-12);
        let off: Vec<f64> = beats.iter().map(|t| t + 0.05).collect();
        assert!((align_score(&beats, &off, 0.05) - (-0.5f64).exp()).abs() < 1e-9);
        assert_eq!(align_score(&[], &beats, 0.05), 0.0);
    }

    #[test]
    fn motion_beats_of_a_bouncing_joint() {
        // Speed |sin| with minima every 0.5 s.
        let dt = 1.0 / 60.0;
        let pos: Vec<Vec3> = (0..600).map(|f| {
            let t = f as f64 * dt;
            Vec3::new(0.0, (0.1 * (2.0 * std::f64::consts::PI * t).cos()) as f32, 0.0)
        }).collect();
        let mb = motion_beats(&pos, 1, dt, 0.05);
        assert!(mb.len() >= 18, "{}", mb.len());
        for w in mb.windows(2) {
            assert!((w[1] - w[0] - 0.5).abs() < 0.05, "{:?}", w);
        }
    }
}

/// Joint speed and acceleration near junctions against inside segments: a jump at a junction
/// shows as a spike there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Continuity {
    /// Frames within this many of a junction count as "around" it.
    pub window_frames: usize,
    pub junction_max_speed_m_s: f64,
    pub inside_max_speed_m_s: f64,
    pub junction_max_accel_m_s2: f64,
    pub inside_max_accel_m_s2: f64,
    pub junction_p99_accel_m_s2: f64,
    pub inside_p99_accel_m_s2: f64,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Largest per-joint speed and acceleration per frame, split by distance to a junction.
pub fn continuity(positions: &[Vec3], joints: usize, frame_time_s: f64, junction_frames: &[usize], window_frames: usize) -> Continuity {
    let frames = positions.len() / joints.max(1);
    let dt = frame_time_s as f32;
    let near = |f: usize| junction_frames.iter().any(|&j| f + window_frames >= j && f <= j + window_frames);
    let (mut js, mut is, mut ja, mut ia) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for f in 1..frames.saturating_sub(1) {
        let mut vmax = 0.0f32;
        let mut amax = 0.0f32;
        for j in 0..joints {
            let p0 = positions[(f - 1) * joints + j];
            let p1 = positions[f * joints + j];
            let p2 = positions[(f + 1) * joints + j];
            vmax = vmax.max(((p2 - p0) / (2.0 * dt)).length());
            amax = amax.max(((p2 - 2.0 * p1 + p0) / (dt * dt)).length());
        }
        if near(f) {
            js.push(vmax as f64);
            ja.push(amax as f64);
        } else {
            is.push(vmax as f64);
            ia.push(amax as f64);
        }
    }
    let max = |v: &[f64]| v.iter().cloned().fold(f64::NAN, f64::max);
    Continuity {
        window_frames,
        junction_max_speed_m_s: max(&js),
        inside_max_speed_m_s: max(&is),
        junction_max_accel_m_s2: max(&ja),
        inside_max_accel_m_s2: max(&ia),
        junction_p99_accel_m_s2: percentile(&mut ja, 0.99),
        inside_p99_accel_m_s2: percentile(&mut ia, 0.99),
    }
}
