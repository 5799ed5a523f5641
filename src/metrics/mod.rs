//! The field's dance measures (METHOD.md section 6), each reported with what it was measured
//! on (fps, clip length, number of clips, reference set): published numbers are not comparable
//! without them.
//!
//! - Beat Align Score in both directions ([`beat_align`]): motion beats to the nearest music
//!   beat (AIST++/FACT) and music beats to the nearest motion beat (Bailando), each with its
//!   own motion-beat detector; sigma in seconds.
//! - Physical Foot Contact (EDGE, Tseng et al. 2023) and the foot-skating ratio ([`foot`]).
//! - Kinetic (Onuma et al. 2008) and geometric (Mueller et al. 2005) features per clip
//!   ([`crate::features::kinetic`], [`geometric`]), with FID and Div against the database's
//!   own dances ([`fid`]).
//! - [`measures`]: all of them over a set of dances (the database's, synthesized, random), with
//!   the set-level scores of each group.
//!
//! Every measure reads a [`Body`]: the skeleton's points placed by forward kinematics and the
//! parts found by the [`JointMap`]. `upstream_quirks` reproduces the two known bugs of the
//! common public code (the kinetic acceleration's operator precedence, 120 fps assumed in the
//! geometric velocities); it is off by default and printed beside every number.

pub mod beat_align;
pub mod couple;
pub mod evaluate;
pub mod fid;
pub mod foot;
pub mod geometric;
pub mod joints;
pub mod junctions;
pub mod measures;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use beat_align::{BeatAlignSettings, BeatAlignment, align_score, beat_alignment};
pub use foot::{Pfc, Skating, SkatingSettings};
pub use joints::{Body, JointMap, Parts};

/// Settings of the measures (`[metrics]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSettings {
    /// sigma of the Beat Align Score, seconds. Default 0.05 (3 frames at 60 fps, as published).
    pub bas_sigma_s: f64,
    /// FACT's motion beats are minima over this much motion on each side, seconds. Default
    /// 0.1667 (their `order=10` at 60 fps).
    pub fact_extrema_order_s: f64,
    /// Bailando's Gaussian smoothing of the joint speed, seconds. Default 0.0833 (their 5
    /// frames at 60 fps).
    pub bailando_smoothing_s: f64,
    /// PFC is computed at this frame rate, fps. Default 30 (EDGE's).
    pub pfc_fps: f64,
    /// ... on consecutive clips of this length, seconds. Default 5 (EDGE's).
    pub pfc_clip_s: f64,
    /// Foot-skating thresholds.
    pub skating: SkatingSettings,
    /// Clip length of the feature distributions (FID, Div), seconds. Default 5.
    pub clip_s: f64,
    /// Reproduce the common public code's two bugs (kinetic acceleration precedence; 1/120 s
    /// frame time in the geometric velocities). Default false.
    pub upstream_quirks: bool,
    /// Random segment sequences assembled per synthesized dance for the random baseline of
    /// the beat alignment. Default 3.
    pub random_baselines: usize,
    /// The joint map (a dataset manifest's `[joint_map]` takes precedence for its files).
    pub joint_map: JointMap,
    /// Frame rate at which the angular-velocity jump of junctions and of the database's own
    /// frames is measured (both resampled to it), fps. Default 60. See [`junctions`].
    pub jump_fps: f64,
    /// The jump statistic of a frame is the largest within this much on either side, seconds.
    /// Default 0.1 (half the default blend window).
    pub jump_window_s: f64,
    /// Clips per subsample when groups of dances are compared at equal counts (FID, KID, Div);
    /// 0 = half the smallest group's clips. Default 0.
    pub equal_clips: usize,
    /// Subsamples drawn per group at that count. Default 200.
    pub subsamples: usize,
}

impl Default for MetricsSettings {
    fn default() -> Self {
        Self {
            bas_sigma_s: 0.05,
            fact_extrema_order_s: 10.0 / 60.0,
            bailando_smoothing_s: 5.0 / 60.0,
            pfc_fps: 30.0,
            pfc_clip_s: 5.0,
            skating: SkatingSettings::default(),
            clip_s: 5.0,
            upstream_quirks: false,
            random_baselines: 3,
            joint_map: JointMap::default(),
            jump_fps: 60.0,
            jump_window_s: 0.1,
            equal_clips: 0,
            subsamples: 200,
        }
    }
}

impl MetricsSettings {
    /// Rejects settings that would make a measure meaningless (a zero sigma, a zero rate...).
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if !(self.jump_fps > 0.0 && self.jump_fps <= 1000.0) {
            return Err(format!("metrics.jump_fps must lie in (0, 1000], got {}", self.jump_fps).into());
        }
        if !(self.jump_window_s >= 0.0 && self.jump_window_s.is_finite()) {
            return Err(
                format!("metrics.jump_window_s must be a finite number >= 0, got {}", self.jump_window_s).into()
            );
        }
        for (name, v) in [
            ("metrics.bas_sigma_s", self.bas_sigma_s),
            ("metrics.pfc_fps", self.pfc_fps),
            ("metrics.pfc_clip_s", self.pfc_clip_s),
            ("metrics.clip_s", self.clip_s),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{name} must be positive, got {v}").into());
            }
        }
        for (name, v) in [
            ("metrics.fact_extrema_order_s", self.fact_extrema_order_s),
            ("metrics.bailando_smoothing_s", self.bailando_smoothing_s),
            ("metrics.skating.ankle_height_m", self.skating.ankle_height_m),
            ("metrics.skating.toe_height_m", self.skating.toe_height_m),
            ("metrics.skating.slide_speed_m_s", self.skating.slide_speed_m_s),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("{name} must be 0 or more, got {v}").into());
            }
        }
        use crate::util::toml_file::in_range;
        in_range("metrics.jump_window_s", self.jump_window_s, 0.0, 2.0)?;
        in_range("metrics.bas_sigma_s", self.bas_sigma_s, 0.0, 1.0)?;
        in_range("metrics.fact_extrema_order_s", self.fact_extrema_order_s, 0.0, 1.0)?;
        in_range("metrics.bailando_smoothing_s", self.bailando_smoothing_s, 0.0, 1.0)?;
        in_range("metrics.pfc_fps", self.pfc_fps, 1.0, 240.0)?;
        in_range("metrics.pfc_clip_s", self.pfc_clip_s, 0.5, 60.0)?;
        in_range("metrics.clip_s", self.clip_s, 0.5, 60.0)?;
        in_range("metrics.random_baselines", self.random_baselines, 0, 100)?;
        in_range("metrics.equal_clips", self.equal_clips, 0, 100_000)?;
        in_range("metrics.subsamples", self.subsamples, 1, 10_000)?;
        in_range("metrics.skating.ankle_height_m", self.skating.ankle_height_m, 0.0, 1.0)?;
        in_range("metrics.skating.toe_height_m", self.skating.toe_height_m, 0.0, 1.0)?;
        in_range("metrics.skating.slide_speed_m_s", self.skating.slide_speed_m_s, 0.0, 10.0)?;
        if let Some(g) = self.skating.ground_m {
            in_range("metrics.skating.ground_m", g, -10.0, 10.0)?;
        }
        Ok(())
    }

    pub fn jump_setting(&self) -> junctions::JumpSetting {
        junctions::JumpSetting { fps: self.jump_fps, window_s: self.jump_window_s }
    }

    pub fn beat_align(&self) -> BeatAlignSettings {
        BeatAlignSettings {
            sigma_s: self.bas_sigma_s,
            fact_extrema_order_s: self.fact_extrema_order_s,
            bailando_smoothing_s: self.bailando_smoothing_s,
        }
    }
}

/// Beat Align Scores of a body (frame 0 at music time `start_s`) against beats (music time).
pub fn body_beat_alignment(body: &Body, start_s: f64, beats_s: &[f64], settings: &MetricsSettings) -> BeatAlignment {
    beat_alignment(
        &body.part_positions(),
        joints::PARTS.len(),
        body.frame_time_s,
        start_s,
        beats_s,
        &settings.beat_align(),
    )
}

/// Kinetic (57 = 19 parts x 3) and geometric (32) features of consecutive clips of `clip_s`
/// (a motion shorter than one clip is one clip).
pub fn clip_features(
    body: &Body,
    scale: &geometric::BodyScale,
    clip_s: f64,
    quirks: bool,
) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let len = ((clip_s / body.frame_time_s).round() as usize).max(3);
    let mut spans: Vec<(usize, usize)> =
        (0..).map(|k| (k * len, (k + 1) * len)).take_while(|&(_, e)| e <= body.frames).collect();
    if spans.is_empty() && body.frames >= 3 {
        spans.push((0, body.frames));
    }
    let mut kin = Vec::with_capacity(spans.len());
    let mut geo = Vec::with_capacity(spans.len());
    for (a, b) in spans {
        let clip = body.slice(a, b);
        kin.push(kinetic_of(&clip, quirks));
        if let Some(g) = geometric::geometric_features(&clip, scale, quirks) {
            geo.push(g);
        }
    }
    (kin, geo)
}

/// Kinetic features of a body's parts; with the quirks, after moving the first frame's root to
/// the origin, as the public code does (its buggy term depends on position). The public code
/// does that once per sequence and measures the whole sequence: set `clip_s` to the sequence's
/// length to reproduce its numbers exactly (here each clip is moved on its own).
pub fn kinetic_of(body: &Body, quirks: bool) -> Vec<f32> {
    let mut pts = body.part_positions();
    if quirks && !pts.is_empty() {
        let r = pts[0];
        pts.iter_mut().for_each(|p| *p -= r);
    }
    crate::features::kinetic::kinetic_features_with(&pts, joints::PARTS.len(), body.frame_time_s, quirks)
}

/// Every measure of one dance, with what it was measured on (`choreo metrics --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DanceMeasures {
    pub fps: f64,
    /// Length of the dance, seconds (the clip the beat scores and skating cover).
    pub clip_s: f64,
    pub frames: usize,
    /// Whose beats the scores use: "music" or "motion" (the dance's own detected beats).
    pub beats_source: String,
    pub bas_motion_to_music: f64,
    pub bas_music_to_motion: f64,
    pub bas_sigma_s: f64,
    pub music_beats: usize,
    pub motion_beats_fact: usize,
    pub motion_beats_bailando: usize,
    pub pfc: f64,
    pub pfc_fps: f64,
    pub pfc_clip_s: f64,
    pub pfc_clips: usize,
    pub foot_skating_ratio: f64,
    pub skating: Skating,
    pub skating_settings: SkatingSettings,
    /// Mean over the dance's feature clips (`feature_clip_s`) of the kinetic features: per part
    /// ([`joints::PARTS`] order) horizontal and vertical squared speed and acceleration.
    pub kinetic: Vec<f32>,
    /// Mean over the feature clips of the 32 geometric relations.
    pub geometric: Vec<f32>,
    pub feature_clip_s: f64,
    pub feature_clips: usize,
    pub upstream_quirks: bool,
    /// FID and Div against a reference set, when one was given.
    pub distributions: Option<evaluate::DistributionScores>,
}

fn mean_rows(rows: &[Vec<f32>]) -> Vec<f32> {
    let Some(first) = rows.first() else { return vec![] };
    let mut m = vec![0.0f64; first.len()];
    for r in rows {
        m.iter_mut().zip(r).for_each(|(a, &b)| *a += b as f64);
    }
    m.into_iter().map(|v| (v / rows.len() as f64) as f32).collect()
}

/// Measures one dance against beats (music time; frame 0 at `start_s`).
pub fn measure(
    body: &Body,
    start_s: f64,
    beats_s: &[f64],
    beats_source: &str,
    settings: &MetricsSettings,
) -> DanceMeasures {
    measure_with_clips(body, start_s, beats_s, beats_source, settings).0
}

/// [`measure`], and the kinetic and geometric features of each clip (for FID and Div against a
/// reference, without computing them twice).
pub fn measure_with_clips(
    body: &Body,
    start_s: f64,
    beats_s: &[f64],
    beats_source: &str,
    settings: &MetricsSettings,
) -> (DanceMeasures, Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let ba = body_beat_alignment(body, start_s, beats_s, settings);
    let pfc = foot::physical_foot_contact(body, settings.pfc_fps, settings.pfc_clip_s);
    let skating = foot::foot_skating(body, &settings.skating);
    let scale = geometric::BodyScale::of(body);
    let (kin, geo) = clip_features(body, &scale, settings.clip_s, settings.upstream_quirks);
    let m = DanceMeasures {
        fps: 1.0 / body.frame_time_s,
        clip_s: body.frames as f64 * body.frame_time_s,
        frames: body.frames,
        beats_source: beats_source.to_string(),
        bas_motion_to_music: ba.motion_to_music,
        bas_music_to_motion: ba.music_to_motion,
        bas_sigma_s: ba.sigma_s,
        music_beats: ba.music_beats,
        motion_beats_fact: ba.motion_beats,
        motion_beats_bailando: ba.motion_beats_bailando,
        pfc: pfc.pfc,
        pfc_fps: pfc.fps,
        pfc_clip_s: pfc.clip_s,
        pfc_clips: pfc.clips,
        foot_skating_ratio: skating.ratio,
        skating,
        skating_settings: settings.skating.clone(),
        kinetic: mean_rows(&kin),
        geometric: mean_rows(&geo),
        feature_clip_s: settings.clip_s,
        feature_clips: kin.len(),
        upstream_quirks: settings.upstream_quirks,
        distributions: None,
    };
    (m, kin, geo)
}

impl DanceMeasures {
    /// The two Beat Align Scores as one record.
    pub fn beat_alignment(&self) -> BeatAlignment {
        BeatAlignment {
            music_to_motion: self.bas_music_to_motion,
            motion_to_music: self.bas_motion_to_music,
            sigma_s: self.bas_sigma_s,
            music_beats: self.music_beats,
            motion_beats: self.motion_beats_fact,
            motion_beats_bailando: self.motion_beats_bailando,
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
pub fn continuity(
    positions: &[Vec3],
    joints: usize,
    frame_time_s: f64,
    junction_frames: &[usize],
    window_frames: usize,
) -> Continuity {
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

#[cfg(test)]
mod tests {
    //! Each measure on constructed motions with known answers.
    use super::*;
    use glam::Vec3;

    /// A standing body (metres, Y up, facing +z, left = +x), the 19 parts as its points.
    fn standing() -> Vec<Vec3> {
        [
            (0.0, 0.95, 0.0),
            (0.0, 1.05, 0.0),
            (0.0, 1.25, 0.0),
            (0.0, 1.45, 0.0),
            (0.0, 1.60, 0.0),
            (0.18, 1.42, 0.0),
            (-0.18, 1.42, 0.0),
            (0.20, 1.15, 0.0),
            (-0.20, 1.15, 0.0),
            (0.20, 0.90, 0.05),
            (-0.20, 0.90, 0.05),
            (0.10, 0.92, 0.0),
            (-0.10, 0.92, 0.0),
            (0.10, 0.50, 0.02),
            (-0.10, 0.50, 0.02),
            (0.10, 0.08, 0.0),
            (-0.10, 0.08, 0.0),
            (0.10, 0.02, 0.15),
            (-0.10, 0.02, 0.15),
        ]
        .iter()
        .map(|&(x, y, z)| Vec3::new(x, y, z))
        .collect()
    }

    /// A body of `frames` frames at `fps`: frame `f` is the standing pose moved by `motion(f, t)`
    /// per point (`(point, t) -> offset`).
    fn body(frames: usize, fps: f64, motion: impl Fn(usize, f64) -> Vec3) -> Body {
        let pose = standing();
        let points = (0..frames)
            .flat_map(|f| pose.iter().enumerate().map(move |(i, &p)| (i, f, p)))
            .map(|(i, f, p)| p + motion(i, f as f64 / fps))
            .collect();
        Body { points, stride: 19, frames, frame_time_s: 1.0 / fps, parts: Parts::in_order() }
    }

    #[test]
    fn a_dancer_standing_still() {
        let b = body(600, 60.0, |_, _| Vec3::ZERO);
        let s = MetricsSettings::default();
        let m = measure(&b, 0.0, &[0.5, 1.0, 1.5], "music", &s);
        assert_eq!(m.pfc, 0.0);
        assert_eq!(m.foot_skating_ratio, 0.0);
        assert!(m.skating.contact_frames > 0, "both feet stand on the ground");
        assert!(m.kinetic.iter().all(|&k| k.abs() < 1e-9), "{:?}", m.kinetic);
        assert_eq!((m.motion_beats_fact, m.motion_beats_bailando), (0, 0), "no speed minima in a still body");
        assert_eq!((m.bas_motion_to_music, m.bas_music_to_motion), (0.0, 0.0));
        assert_eq!(m.pfc_clips, 2, "10 s at EDGE's 5 s clips");
        // Standing, nothing is fast, the hands hang below the neck: every velocity relation is 0.
        for i in [0, 1, 4, 5, 9, 10, 11, 12, 13, 21, 22, 31] {
            assert_eq!(m.geometric[i], 0.0, "relation {i}");
        }
        // The trunk is upright (neck-root at 90 degrees to the floor plane's normal... no: 0
        // degrees to Y, outside (70, 110)); knees straight (180 degrees, outside (0, 110)).
        assert_eq!(m.geometric[28], 0.0);
        assert_eq!((m.geometric[19], m.geometric[20]), (0.0, 0.0));
    }

    #[test]
    fn a_foot_sliding_at_a_known_speed() {
        // The left foot (ankle and toe) slides along x on the floor; the right stands.
        let slide = |v: f32| {
            move |i: usize, t: f64| if i == 15 || i == 17 { Vec3::new(v * t as f32, 0.0, 0.0) } else { Vec3::ZERO }
        };
        let s = MetricsSettings::default();
        let fast = foot::foot_skating(&body(300, 60.0, slide(0.5)), &s.skating);
        assert!((fast.ratio - 0.5).abs() < 1e-9, "left slides in every contact frame, right never: {fast:?}");
        let slow = foot::foot_skating(&body(300, 60.0, slide(0.2)), &s.skating);
        assert_eq!(slow.ratio, 0.0, "0.2 m/s is under the 0.3 m/s threshold");
        // Its kinetic features: horizontal squared speed v^2, nothing vertical, no acceleration.
        let k = kinetic_of(&body(300, 60.0, slide(0.5)), false);
        let toe = 17 * 3;
        assert!(
            (k[toe] - 0.25).abs() < 1e-4 && k[toe + 1].abs() < 1e-9 && k[toe + 2].abs() < 1e-3,
            "{:?}",
            &k[toe..toe + 3]
        );
    }

    #[test]
    fn pfc_of_known_foot_speeds_and_root_acceleration() {
        // At 30 fps (EDGE's rate, no resampling): every ankle and toe moves u m per frame
        // horizontally and the root accelerates upward at a constant rate, so a / max a = 1
        // and each clip scores u * u.
        let u = 0.01f32;
        let b = body(300, 30.0, |i, t| {
            let f = (t * 30.0) as f32;
            match i {
                0 => Vec3::new(0.0, (0.5 * 2.0 * t * t) as f32, 0.0),
                15..=18 => Vec3::new(u * f, 0.0, 0.0),
                _ => Vec3::ZERO,
            }
        });
        let p = foot::physical_foot_contact(&b, 30.0, 5.0);
        assert_eq!(p.clips, 2);
        // (f32 positions leave the second differences of the root a part in 1000 apart.)
        assert!((p.pfc / (10000.0 * (u * u) as f64) - 1.0).abs() < 0.005, "{p:?}");
        // Planted feet score 0 whatever the root does.
        let planted = body(300, 30.0, |i, t| if i == 0 { Vec3::new(0.0, (t * t) as f32, 0.0) } else { Vec3::ZERO });
        assert_eq!(foot::physical_foot_contact(&planted, 30.0, 5.0).pfc, 0.0);
    }

    /// A bouncing body (every point together) turning around every half period, the first
    /// time at `phase_s`.
    fn bouncing(period_s: f64, phase_s: f64) -> Body {
        body(1200, 60.0, move |_, t| {
            Vec3::new(0.0, (0.05 * (2.0 * std::f64::consts::PI * (t - phase_s) / period_s).cos()) as f32, 0.0)
        })
    }

    #[test]
    fn motion_beats_on_the_music_beats_and_a_shifted_copy() {
        // The public detectors read speed a frame apart: FACT's speed at frame f is the step
        // f-1 -> f, Bailando's the step f -> f+1. A turnaround half a frame before a beat puts
        // FACT's minimum on the beat and Bailando's one frame (16.7 ms) before it.
        let s = MetricsSettings::default();
        let half = 1.0 / 120.0;
        let beats: Vec<f64> = (1..40).map(|k| k as f64 * 0.5).collect();
        let score = |d: f64| (-(d * d) / (2.0 * 0.05 * 0.05)).exp();
        let on = body_beat_alignment(&bouncing(1.0, -half), 0.0, &beats, &s);
        assert!(on.motion_beats >= 38 && on.motion_beats_bailando >= 38, "{on:?}");
        assert!(on.motion_to_music > 0.999, "{on:?}");
        assert!((on.music_to_motion - score(1.0 / 60.0)).abs() < 0.01, "{on:?}");
        // The same dance 3 frames (50 ms) late: each score falls to exp(-d^2 / 2 sigma^2) of its
        // distance (beats are whole frames, so the shift is too).
        let late = body_beat_alignment(&bouncing(1.0, 0.05 - half), 0.0, &beats, &s);
        assert!((late.motion_to_music - score(0.05)).abs() < 0.01, "{} vs {}", late.motion_to_music, score(0.05));
        assert!(
            (late.music_to_motion - score(0.05 - 1.0 / 60.0)).abs() < 0.01,
            "{} vs {}",
            late.music_to_motion,
            score(0.05 - 1.0 / 60.0)
        );
        // Half a beat late (on the off-beats): nothing.
        let off = body_beat_alignment(&bouncing(1.0, 0.25 - half), 0.0, &beats, &s);
        assert!(off.motion_to_music < 0.01 && off.music_to_motion < 0.01, "{off:?}");
        // The dance's own start time moves its beats into music time.
        let started = body_beat_alignment(&bouncing(1.0, -half), 0.05, &beats, &s);
        assert!((started.motion_to_music - score(0.05)).abs() < 0.01);
    }

    #[test]
    fn geometric_velocity_relations_and_the_120_fps_quirk() {
        // The whole body drifts forward at 1.5 humerus lengths per second: under the root's
        // "fast" threshold (2.3), unless velocities assume 120 fps on 60 fps data (doubled: 3.0).
        let b0 = body(2, 60.0, |_, _| Vec3::ZERO);
        let scale = geometric::BodyScale::of(&b0);
        let hl = scale.humerus;
        assert!((hl - (0.02f32 * 0.02 + 0.27 * 0.27).sqrt()).abs() < 1e-5);
        let b = body(120, 60.0, move |_, t| Vec3::new(0.0, 0.0, 1.5 * hl * t as f32));
        let right = geometric::geometric_features(&b, &scale, false).unwrap();
        let quirk = geometric::geometric_features(&b, &scale, true).unwrap();
        assert_eq!(right[31], 0.0);
        assert_eq!(quirk[31], 1.0);
        // Lifting the right ankle above 1.2 humerus lengths over the lowest point.
        let lifted = body(10, 60.0, move |i, _| if i == 16 { Vec3::new(0.0, 1.3 * hl, 0.0) } else { Vec3::ZERO });
        let g = geometric::geometric_features(&lifted, &scale, false).unwrap();
        assert_eq!((g[16], g[17]), (1.0, 0.0));
    }

    #[test]
    fn settings_that_would_break_a_measure_are_refused() {
        assert!(MetricsSettings::default().validate().is_ok());
        let bad = MetricsSettings { bas_sigma_s: 0.0, ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("metrics.bas_sigma_s"));
        let bad = MetricsSettings { pfc_fps: -30.0, ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("metrics.pfc_fps"));
        // One clip has no covariance: no FID rather than a NaN.
        assert!(fid::score(&[vec![1.0, 2.0]], &[vec![0.0, 1.0], vec![1.0, 0.0], vec![2.0, 2.0]]).is_none());
    }

    #[test]
    fn resampling_keeps_the_motion() {
        let b = body(121, 60.0, |_, t| Vec3::new(t as f32, 0.0, 0.0));
        let r = b.resampled(30.0);
        assert_eq!(r.frames, 61);
        assert!((r.at(60, 0).x - 2.0).abs() < 1e-5 && (r.at(31, 0).x - 31.0 / 30.0).abs() < 1e-5);
        // A header's rounded frame time (0.0333333 for 30 fps) counts as the same rate.
        let b = body(10, 1.0 / 0.0333333, |_, _| Vec3::ZERO);
        assert_eq!(b.resampled(30.0).frames, 10);
    }
}
