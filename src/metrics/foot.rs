//! Foot measures: EDGE's Physical Foot Contact score and the foot-skating ratio.

use serde::{Deserialize, Serialize};

use super::joints::Body;

/// A PFC score with what it was measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pfc {
    /// Mean over clips of the per-clip score, times 10000 (EDGE's reporting scale). Lower is
    /// better.
    pub pfc: f64,
    pub fps: f64,
    pub clip_s: f64,
    pub clips: usize,
}

/// EDGE's per-clip score (Tseng et al. 2023, `calc_physical_score`): mean over frames of
/// `min(v_ankle, v_toe)_left * min(v_ankle, v_toe)_right * a_root / max a_root`, with v the
/// horizontal displacement per frame and the root's acceleration (its upward part clamped at
/// 0) from second differences at the body's frame time. Unscaled.
pub fn pfc_clip(body: &Body) -> f64 {
    let n = body.frames;
    if n < 3 {
        return 0.0;
    }
    let p = &body.parts;
    let dt = body.frame_time_s as f32;
    let root_a: Vec<f64> = (0..n - 2)
        .map(|f| {
            let v0 = (body.at(f + 1, p.root) - body.at(f, p.root)) / dt;
            let v1 = (body.at(f + 2, p.root) - body.at(f + 1, p.root)) / dt;
            let mut a = (v1 - v0) / dt;
            a.y = a.y.max(0.0);
            a.length() as f64
        })
        .collect();
    let amax = root_a.iter().cloned().fold(0.0, f64::max);
    if amax <= 0.0 {
        return 0.0;
    }
    let hv = |f: usize, j: usize| {
        let d = body.at(f + 2, j) - body.at(f + 1, j);
        (d.x * d.x + d.z * d.z).sqrt() as f64
    };
    let total: f64 = (0..n - 2)
        .map(|f| hv(f, p.l_ankle).min(hv(f, p.l_toe)) * hv(f, p.r_ankle).min(hv(f, p.r_toe)) * root_a[f] / amax)
        .sum();
    total / (n - 2) as f64
}

/// PFC as EDGE reports it: the motion resampled to `fps` (EDGE: 30), cut into consecutive clips
/// of `clip_s` (EDGE: 5 s; a motion shorter than that is one clip), the clips' mean times 10000.
pub fn physical_foot_contact(body: &Body, fps: f64, clip_s: f64) -> Pfc {
    let b = body.resampled(fps);
    let len = ((clip_s * fps).round() as usize).max(3);
    let mut scores = Vec::new();
    let mut start = 0;
    while start + len <= b.frames {
        scores.push(pfc_clip(&b.slice(start, start + len)));
        start += len;
    }
    if scores.is_empty() {
        scores.push(pfc_clip(&b));
    }
    Pfc { pfc: 10000.0 * scores.iter().sum::<f64>() / scores.len() as f64, fps, clip_s, clips: scores.len() }
}

/// Thresholds of the foot-skating ratio (`[metrics.skating]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkatingSettings {
    /// A foot is in contact when its ankle is at most this high above the ground, metres.
    /// Default 0.08 (LODGE/FineDance's).
    pub ankle_height_m: f64,
    /// ... and its toe at most this high, metres. Default 0.05.
    pub toe_height_m: f64,
    /// A foot in contact slides when its ankle or toe moves faster than this horizontally, m/s.
    /// Default 0.3 (their 1 cm per frame at 30 fps).
    pub slide_speed_m_s: f64,
    /// The ground height, metres; unset: the 2nd percentile over frames of the lowest toe
    /// (motion capture is rarely grounded at exactly 0).
    pub ground_m: Option<f64>,
}

impl Default for SkatingSettings {
    fn default() -> Self {
        Self { ankle_height_m: 0.08, toe_height_m: 0.05, slide_speed_m_s: 0.3, ground_m: None }
    }
}

/// The foot-skating ratio with what it was measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skating {
    /// Mean over the feet (that touch the ground at all) of sliding frames / contact frames; 0
    /// when no foot ever touches (then `contact_frames` is 0).
    pub ratio: f64,
    pub contact_frames: usize,
    pub sliding_frames: usize,
    pub ground_m: f64,
}

/// The share of foot-contact frames in which the foot slides, as follow-up work (LODGE,
/// FineDance) measures it: contact by ankle and toe height above the ground, sliding by the
/// horizontal speed of either (forward differences at the body's frame time).
pub fn foot_skating(body: &Body, s: &SkatingSettings) -> Skating {
    let p = &body.parts;
    let n = body.frames;
    let ground = s.ground_m.unwrap_or_else(|| {
        let mut low: Vec<f64> = (0..n).map(|f| body.at(f, p.l_toe).y.min(body.at(f, p.r_toe).y) as f64).collect();
        low.sort_by(f64::total_cmp);
        low.get(((low.len().max(1) - 1) as f64 * 0.02).round() as usize).copied().unwrap_or(0.0)
    });
    let dt = body.frame_time_s;
    let hspeed = |f: usize, j: usize| {
        let d = body.at(f + 1, j) - body.at(f, j);
        ((d.x * d.x + d.z * d.z).sqrt() as f64) / dt
    };
    let (mut ratios, mut contact_total, mut slide_total) = (Vec::new(), 0, 0);
    for (ankle, toe) in [(p.l_ankle, p.l_toe), (p.r_ankle, p.r_toe)] {
        let (mut contact, mut slide) = (0usize, 0usize);
        for f in 0..n.saturating_sub(1) {
            let down = (body.at(f, ankle).y as f64) <= ground + s.ankle_height_m
                && (body.at(f, toe).y as f64) <= ground + s.toe_height_m;
            if down {
                contact += 1;
                if hspeed(f, ankle) > s.slide_speed_m_s || hspeed(f, toe) > s.slide_speed_m_s {
                    slide += 1;
                }
            }
        }
        if contact > 0 {
            ratios.push(slide as f64 / contact as f64);
        }
        contact_total += contact;
        slide_total += slide;
    }
    let ratio = if ratios.is_empty() { 0.0 } else { ratios.iter().sum::<f64>() / ratios.len() as f64 };
    Skating { ratio, contact_frames: contact_total, sliding_frames: slide_total, ground_m: ground }
}
