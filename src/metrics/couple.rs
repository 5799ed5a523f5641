//! Measures of a couple: two bodies danced together ([`couple_measures`]).
//!
//! - **Partners' distance**: the horizontal distance between the two roots per frame (metres):
//!   its quantiles, and the share of frames outside the captured couples' own range (their
//!   1st to 99th percentile: a pair that drifts apart, or closer than any capture holds).
//! - **Interpenetration**: the share of frames where the two bodies overlap. Each body is a set
//!   of capsules around its bones (torso, hips, shoulders, upper arms, thighs, shins, feet) of
//!   radius [`CAPSULE_RADIUS_M`]; two capsules overlap when their axes come closer than twice
//!   the radius. Forearms and hands are left out: salsa partners hold hands, and hand contact
//!   is the dance, not a collision. A coarse proxy of a body's volume: it flags a torso or a
//!   leg passing through the partner, not a sleeve brushing one.
//! - **The jump of the relative pose at junctions**: where the follower stands in the leader's
//!   frame (the leader's facing from the hips), its change over a window of
//!   [`JUMP_WINDOW_S`] around each junction (metres), against the same change over every
//!   window of the captured couples (its median and 99th percentile: the share of junctions
//!   above that p99).
//! - **Each partner's beat alignment**: the single dancer's Beat Align Scores for each body.
//!
//! Every measure reads [`Body`]s (the joint map's parts), so it is the same on a synthesized
//! couple, on a captured one and on a random couple sequence.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::joints::Body;
use super::{BeatAlignment, MetricsSettings};

/// Radius of every capsule of the interpenetration test, metres (a slim limb: two bones
/// closer than 10 cm overlap).
pub const CAPSULE_RADIUS_M: f32 = 0.05;
/// The window over which the relative pose's jump at a junction is taken, seconds.
pub const JUMP_WINDOW_S: f64 = 0.2;

/// The bones of the interpenetration test, by part (forearms and hands left out).
fn bones(b: &Body) -> Vec<(usize, usize)> {
    let p = &b.parts;
    vec![
        (p.root, p.belly),
        (p.belly, p.chest),
        (p.chest, p.neck),
        (p.neck, p.head),
        (p.chest, p.l_shoulder),
        (p.chest, p.r_shoulder),
        (p.l_shoulder, p.l_elbow),
        (p.r_shoulder, p.r_elbow),
        (p.root, p.l_hip),
        (p.root, p.r_hip),
        (p.l_hip, p.l_knee),
        (p.r_hip, p.r_knee),
        (p.l_knee, p.l_ankle),
        (p.r_knee, p.r_ankle),
        (p.l_ankle, p.l_toe),
        (p.r_ankle, p.r_toe),
    ]
}

/// Distance between the segments `p0 p1` and `q0 q1` (the closest points, clamped to both).
pub fn segment_distance(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> f32 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let (s, t) = if a <= 1e-12 && e <= 1e-12 {
        (0.0, 0.0)
    } else if a <= 1e-12 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(r);
        if e <= 1e-12 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s = if denom > 1e-12 { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p0 + d1 * s) - (q0 + d2 * t)).length()
}

/// Per frame: whether the two bodies' capsules overlap (frames of the shorter body).
pub fn overlapping_frames(a: &Body, b: &Body) -> Vec<bool> {
    let (ba, bb) = (bones(a), bones(b));
    let reach = 2.0 * CAPSULE_RADIUS_M;
    (0..a.frames.min(b.frames))
        .map(|f| {
            ba.iter().any(|&(i, j)| {
                let (p0, p1) = (a.at(f, i), a.at(f, j));
                bb.iter().any(|&(k, l)| segment_distance(p0, p1, b.at(f, k), b.at(f, l)) < reach)
            })
        })
        .collect()
}

/// Per frame: the horizontal distance between the two roots, metres.
pub fn partner_distance(a: &Body, b: &Body) -> Vec<f64> {
    (0..a.frames.min(b.frames))
        .map(|f| {
            let d = a.at(f, a.parts.root) - b.at(f, b.parts.root);
            (d.x as f64).hypot(d.z as f64)
        })
        .collect()
}

/// Per frame: the follower's root in the leader's horizontal facing frame (x: the leader's
/// left, z: ahead), metres. The facing is perpendicular to the hips (left hip minus right,
/// crossed with up).
pub fn relative_positions(lead: &Body, follow: &Body) -> Vec<[f64; 2]> {
    let p = &lead.parts;
    (0..lead.frames.min(follow.frames))
        .map(|f| {
            let side = lead.at(f, p.l_hip) - lead.at(f, p.r_hip);
            let ahead = side.cross(Vec3::Y);
            let yaw = (ahead.x as f64).atan2(ahead.z as f64);
            let d = follow.at(f, follow.parts.root) - lead.at(f, p.root);
            let (s, c) = yaw.sin_cos();
            // Rotate by -yaw about Y: the leader's ahead becomes +Z.
            [c * d.x as f64 - s * d.z as f64, s * d.x as f64 + c * d.z as f64]
        })
        .collect()
}

/// The change of the relative position from `w` frames before frame `j` to `w` after.
fn window_change(rel: &[[f64; 2]], j: usize, w: usize) -> Option<f64> {
    let (a, b) = (j.checked_sub(w)?, j + w);
    let (p, q) = (rel.get(a)?, rel.get(b)?);
    Some((q[0] - p[0]).hypot(q[1] - p[1]))
}

/// Half the jump window in frames at `frame_time_s` (at least 1).
fn half_window(frame_time_s: f64) -> usize {
    ((0.5 * JUMP_WINDOW_S / frame_time_s).round() as usize).max(1)
}

/// What the captured couples do: the range of the partners' distance, and the relative pose's
/// change over every window ([`couple_reference`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CoupleReference {
    /// Pairs and frames measured.
    pub pairs: usize,
    pub frames: usize,
    /// The partners' distance: 1st and 99th percentile, and the median, metres.
    pub distance_p01_m: f64,
    pub distance_p50_m: f64,
    pub distance_p99_m: f64,
    /// The relative pose's change over a window, median and 99th percentile, metres.
    pub window_change_p50_m: f64,
    pub window_change_p99_m: f64,
    /// The captured couples' own share of overlapping frames (the proxy's error on real pairs).
    pub interpenetration_share: f64,
}

/// The reference of captured couples, from (leader, follower) bodies of whole takes.
pub fn couple_reference(pairs: &[(Body, Body)]) -> CoupleReference {
    let mut dist = Vec::new();
    let mut change = Vec::new();
    let (mut overlap, mut frames) = (0usize, 0usize);
    for (a, b) in pairs {
        dist.extend(partner_distance(a, b));
        let rel = relative_positions(a, b);
        let w = half_window(a.frame_time_s);
        change.extend((0..rel.len()).filter_map(|j| window_change(&rel, j, w)));
        let o = overlapping_frames(a, b);
        overlap += o.iter().filter(|&&x| x).count();
        frames += o.len();
    }
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { crate::util::stats::quantile_sorted(v, p) }
    };
    CoupleReference {
        pairs: pairs.len(),
        frames,
        distance_p01_m: q(&mut dist, 0.01),
        distance_p50_m: q(&mut dist, 0.5),
        distance_p99_m: q(&mut dist, 0.99),
        window_change_p50_m: q(&mut change, 0.5),
        window_change_p99_m: q(&mut change, 0.99),
        interpenetration_share: if frames == 0 { f64::NAN } else { overlap as f64 / frames as f64 },
    }
}

/// The couple measures of one dance (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoupleMeasures {
    pub frames: usize,
    /// The partners' distance: 5th, 50th and 95th percentile and mean, metres.
    pub distance_p05_m: f64,
    pub distance_p50_m: f64,
    pub distance_p95_m: f64,
    pub distance_mean_m: f64,
    /// Share of frames whose distance lies outside the captured couples' 1st-99th percentile.
    pub distance_outside_share: f64,
    /// Share of frames where the two bodies' capsules overlap.
    pub interpenetration_share: f64,
    /// The relative pose's change over the window around each junction: mean (metres) and the
    /// share above the captured couples' p99 (None without junctions).
    pub junction_rel_jump_mean_m: Option<f64>,
    pub junction_rel_jump_share: Option<f64>,
    /// Each partner's beat alignment.
    pub lead_beat_alignment: BeatAlignment,
    pub follow_beat_alignment: BeatAlignment,
}

/// The couple measures of a dance: two bodies on the same frames (frame 0 at music time
/// `start_s`), its junction frames, the music's beats, against `reference`.
pub fn couple_measures(
    lead: &Body,
    follow: &Body,
    junction_frames: &[usize],
    start_s: f64,
    beats_s: &[f64],
    reference: &CoupleReference,
    settings: &MetricsSettings,
) -> CoupleMeasures {
    let mut dist = partner_distance(lead, follow);
    let outside = dist.iter().filter(|&&d| d < reference.distance_p01_m || d > reference.distance_p99_m).count();
    let n = dist.len().max(1) as f64;
    let mean = dist.iter().sum::<f64>() / n;
    dist.sort_by(f64::total_cmp);
    let q = |p: f64| if dist.is_empty() { f64::NAN } else { crate::util::stats::quantile_sorted(&dist, p) };
    let overlap = overlapping_frames(lead, follow);
    let rel = relative_positions(lead, follow);
    let w = half_window(lead.frame_time_s);
    let jumps: Vec<f64> = junction_frames.iter().filter_map(|&j| window_change(&rel, j, w)).collect();
    CoupleMeasures {
        frames: dist.len(),
        distance_p05_m: q(0.05),
        distance_p50_m: q(0.5),
        distance_p95_m: q(0.95),
        distance_mean_m: mean,
        distance_outside_share: outside as f64 / n,
        interpenetration_share: overlap.iter().filter(|&&x| x).count() as f64 / overlap.len().max(1) as f64,
        junction_rel_jump_mean_m: crate::util::mean(&jumps),
        junction_rel_jump_share: (!jumps.is_empty())
            .then(|| jumps.iter().filter(|&&j| j > reference.window_change_p99_m).count() as f64 / jumps.len() as f64),
        lead_beat_alignment: super::body_beat_alignment(lead, start_s, beats_s, settings),
        follow_beat_alignment: super::body_beat_alignment(follow, start_s, beats_s, settings),
    }
}

/// A couple dance measured beside the database's captured couples and a random couple
/// sequence on the same bars ([`super::evaluate::couple_report`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoupleReport {
    pub dance: CoupleMeasures,
    /// A random sequence of couple segments (fixed bars kept), assembled the same way, seeded
    /// by the synthesis seed.
    pub random: CoupleMeasures,
    pub captured: CoupleReference,
}
