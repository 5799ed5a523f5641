//! What a simulated choreographer wants, in terms of its own: named, interpretable properties
//! of every segment and its geometric features, each z-scored over the database, so that a
//! user's utility and its success are measured outside the system's own D and Sim.
//!
//! Properties (raw units in brackets; every one z-scored over all segments):
//! - `intensity`: the segment's mean W(f) (paper Eq. 2) [m/s summed over joints];
//! - `foot_speed`: mean horizontal speed of the two ankles [m/s];
//! - `arm_energy`: mean squared speed of the two wrists relative to the root, in the root's
//!   facing frame [m^2/s^2];
//! - `vertical_bounce`: standard deviation of the root's height [m];
//! - `turn_rate`: mean absolute yaw rate of the hip line (the root's facing) [rad/s];
//! - `travel`: horizontal displacement of the root from first to last frame [m].
//!
//! Every speed is a central difference over +-0.05 s, robust to marker jitter, and every
//! property is z-scored over the segments that may be shown (capture glitches left out, see
//! [`crate::motion::quality`]).
//!
//! The body parts come from the database's joint map (or the metrics' default), as the
//! field's measures read them.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::metrics::geometric::{BodyScale, GEOMETRIC_DIM, geometric_features};
use crate::metrics::{Body, JointMap};
use crate::motion::MotionDatabase;

/// The property names a style user may weight, in table order.
pub const PROPERTIES: [&str; 6] = ["intensity", "foot_speed", "arm_energy", "vertical_bounce", "turn_rate", "travel"];

/// Per-segment properties and geometric features, z-scored over the database.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TasteTable {
    pub segments: usize,
    /// `PROPERTIES.len() x segments`, z-scored per property (a property constant over the
    /// database is 0).
    pub z: Vec<Vec<f64>>,
    /// `segments x GEOMETRIC_DIM`, z-scored per column (Mueller et al.'s relations, averaged
    /// over the segment).
    pub geometric: Vec<f32>,
}

/// The span of the properties' derivatives, seconds: a central difference over +-0.05 s, so that
/// marker noise (which reverses every frame) does not pass for speed (METHOD.md section 7).
const DERIVATIVE_HALF_SPAN_S: f64 = 0.05;

/// The angle `d` wrapped into (-pi, pi].
fn wrap(mut d: f64) -> f64 {
    while d > std::f64::consts::PI {
        d -= std::f64::consts::TAU;
    }
    while d <= -std::f64::consts::PI {
        d += std::f64::consts::TAU;
    }
    d
}

/// The six raw properties of frames `[0, frames)` of `body`, with the segment's mean W(f).
/// Speeds are central differences over +-[`DERIVATIVE_HALF_SPAN_S`]; the wrists are taken
/// relative to the root in the root's facing frame (the hip line's yaw), so that turning the
/// whole body does not count as moving the arms.
fn properties(body: &Body, mean_intensity: f64) -> [f64; 6] {
    let p = &body.parts;
    let dt = body.frame_time_s.max(1e-9);
    let n = body.frames;
    let k = ((DERIVATIVE_HALF_SPAN_S / dt).round() as usize).max(1);
    let (mut foot, mut arm, mut turn, mut count) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    let yaw = |f: usize| {
        let h = body.at(f, p.r_hip) - body.at(f, p.l_hip);
        (h.z as f64).atan2(h.x as f64)
    };
    let horiz = |v: Vec3| (v.x as f64).hypot(v.z as f64);
    // A wrist relative to the root, turned into the root's facing frame (about +Y).
    let facing = |f: usize, j: usize| {
        let r = body.at(f, j) - body.at(f, p.root);
        let (s, c) = yaw(f).sin_cos();
        let (x, z) = (r.x as f64, r.z as f64);
        [c * x + s * z, r.y as f64, -s * x + c * z]
    };
    let span = 2.0 * k as f64 * dt;
    if n > 2 * k {
        for f in k..n - k {
            let (a, b) = (f - k, f + k);
            foot += 0.5
                * (horiz(body.at(b, p.l_ankle) - body.at(a, p.l_ankle))
                    + horiz(body.at(b, p.r_ankle) - body.at(a, p.r_ankle)))
                / span;
            let sq = |j: usize| {
                let (x, y) = (facing(b, j), facing(a, j));
                ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)) / (span * span)
            };
            arm += 0.5 * (sq(p.l_wrist) + sq(p.r_wrist));
            turn += wrap(yaw(b) - yaw(a)).abs() / span;
            count += 1;
        }
    }
    let steps = count.max(1) as f64;
    let heights: Vec<f64> = (0..n).map(|f| body.at(f, p.root).y as f64).collect();
    let bounce = crate::util::std_dev(&heights);
    let travel = if n > 0 { horiz(body.at(n - 1, p.root) - body.at(0, p.root)) } else { 0.0 };
    [mean_intensity, foot / steps, arm / steps, bounce, turn / steps, travel]
}

/// Z-scores `v` in place by the mean and sd of the entries where `keep` holds (population sd;
/// a constant column becomes 0).
fn z_score_over(v: &mut [f64], keep: &[bool]) {
    let kept: Vec<f64> = v.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect();
    let n = kept.len().max(1) as f64;
    let m = kept.iter().sum::<f64>() / n;
    let sd = (kept.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt();
    for x in v.iter_mut() {
        *x = if sd > 1e-12 { (*x - m) / sd } else { 0.0 };
    }
}

impl TasteTable {
    /// Computes the table for every segment of `db`, reading the body through `map`.
    pub fn compute(db: &MotionDatabase, map: &JointMap) -> Result<TasteTable, crate::motion::MotionError> {
        use rayon::prelude::*;
        let n = db.segments.len();
        let bodies: Vec<(Body, BodyScale)> = db
            .takes
            .par_iter()
            .map(|t| {
                let b = crate::metrics::evaluate::take_body(db, t, map)?;
                let s = BodyScale::of(&b);
                Ok((b, s))
            })
            .collect::<Result<_, crate::motion::MotionError>>()?;
        let per: Vec<([f64; 6], Vec<f32>)> = db
            .segments
            .par_iter()
            .map(|s| {
                let (body, scale) = &bodies[s.take.index()];
                let clip = body.slice(s.start_frame, s.end_frame.min(body.frames));
                let g = geometric_features(&clip, scale, false).unwrap_or_else(|| vec![0.0; GEOMETRIC_DIM]);
                (properties(&clip, s.mean_intensity), g)
            })
            .collect();
        let mut raw = vec![vec![0.0; n]; PROPERTIES.len()];
        let mut geometric = Vec::with_capacity(n * GEOMETRIC_DIM);
        for (s, (props, g)) in per.iter().enumerate() {
            for (k, v) in props.iter().enumerate() {
                raw[k][s] = if v.is_finite() { *v } else { 0.0 };
            }
            geometric.extend_from_slice(g);
        }
        // Z-scored over the segments that may be shown: a capture glitch's outlying speed
        // would otherwise set every user's scale.
        let keep: Vec<bool> = db.excluded_mask().iter().map(|e| !e).collect();
        let mut z = raw;
        z.iter_mut().for_each(|c| z_score_over(c, &keep));
        crate::features::kinetic::z_score_columns(&mut geometric, n, GEOMETRIC_DIM);
        Ok(TasteTable { segments: n, z, geometric })
    }

    /// Index of a property by name.
    pub fn property(name: &str) -> Option<usize> {
        PROPERTIES.iter().position(|p| *p == name)
    }

    /// The z-scored geometric features of a segment.
    pub fn geometric_row(&self, s: usize) -> &[f32] {
        &self.geometric[s * GEOMETRIC_DIM..(s + 1) * GEOMETRIC_DIM]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Parts;

    /// A body of 19 points standing still, then translated along +X at 1 m/s and turning.
    fn body(frames: usize, speed: f32, turn_rad_s: f32) -> Body {
        let dt = 0.1f32;
        let mut points = Vec::new();
        for f in 0..frames {
            let t = f as f32 * dt;
            let base = Vec3::new(speed * t, 1.0 + 0.05 * (t * 7.0).sin(), 0.0);
            let a = turn_rad_s * t;
            let (c, s) = (a.cos(), a.sin());
            for p in 0..19 {
                // Hips 0.2 m apart along the (turning) x axis; the rest at the root.
                let off = match p {
                    11 => Vec3::new(-0.1 * c, 0.0, -0.1 * s),
                    12 => Vec3::new(0.1 * c, 0.0, 0.1 * s),
                    _ => Vec3::ZERO,
                };
                points.push(base + off);
            }
        }
        Body { points, stride: 19, frames, frame_time_s: dt as f64, parts: Parts::in_order() }
    }

    #[test]
    fn properties_measure_what_they_say() {
        let p = properties(&body(21, 1.0, 0.5), 3.0);
        assert_eq!(p[0], 3.0);
        assert!((p[1] - 1.0).abs() < 1e-4, "ankles travel with the root at 1 m/s: {}", p[1]);
        assert!(p[2].abs() < 1e-6, "wrists do not move relative to the root");
        assert!(p[3] > 0.02 && p[3] < 0.05, "bounce {}", p[3]);
        assert!((p[4] - 0.5).abs() < 1e-3, "turn rate {}", p[4]);
        assert!((p[5] - 2.0).abs() < 1e-4, "2 s at 1 m/s: {}", p[5]);
        let still = properties(&body(21, 0.0, 0.0), 0.0);
        assert!(still[1].abs() < 1e-9 && still[4].abs() < 1e-9 && still[5].abs() < 1e-9);
    }
}
