//! Kinetic features (Onuma, Faloutsos & Hodgins 2008, as AIST++ and Bailando compute them):
//! per body joint, the mean horizontal and vertical kinetic energy (per unit mass) and the mean
//! acceleration magnitude ("energy expenditure"), from world positions.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::body::BodyFrames;
use crate::motion::MotionDatabase;
use crate::util::pod::PodVec;

/// Kinetic features of every segment, raw and z-scored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KineticTable {
    pub dim: usize,
    /// `segments x dim`, raw values.
    pub raw: PodVec<f32>,
    /// `segments x dim`, z-scored per dimension over the database.
    pub z: PodVec<f32>,
    /// Median pairwise Euclidean distance of the z-scored features (the similarity scale).
    pub scale: f64,
}

/// Kinetic features of a motion given as world positions (`frames x joints`), metres, Y up:
/// per joint the mean squared horizontal speed, the mean squared vertical speed and the mean
/// acceleration magnitude, exactly as the public AIST++/Bailando code computes them (speeds
/// averaged over a window of 2 frames each side, no factor 1/2 on the energies). See
/// [`kinetic_features_with`] for the upstream acceleration quirk.
pub fn kinetic_features(positions: &[Vec3], joints: usize, frame_time_s: f64) -> Vec<f32> {
    kinetic_features_with(positions, joints, frame_time_s, false)
}

/// Half-width of the public code's averaging window, frames.
const WINDOW: i64 = 2;

/// [`kinetic_features`]; with `upstream_quirk` the acceleration term reproduces the public
/// code's operator-precedence bug, `v1 = p[k] - p[k-1] / dt` (which makes it depend on where the
/// body stands: the public code first moves the first frame's root to the origin, so callers
/// who want its numbers must do the same).
pub fn kinetic_features_with(positions: &[Vec3], joints: usize, frame_time_s: f64, upstream_quirk: bool) -> Vec<f32> {
    let frames = positions.len().checked_div(joints).unwrap_or(0) as i64;
    let mut out = vec![0.0f32; 3 * joints];
    if frames < 3 {
        return out;
    }
    let dt = frame_time_s;
    for j in 0..joints {
        let p = |f: i64| positions[f as usize * joints + j].as_dvec3();
        let (mut ke_h, mut ke_v, mut acc) = (0.0f64, 0.0f64, 0.0f64);
        for i in 1..frames {
            let (mut v, mut nv) = (glam::DVec3::ZERO, 0);
            let (mut a, mut na) = (glam::DVec3::ZERO, 0);
            for k in i - WINDOW..=i + WINDOW {
                if k - 1 < 0 {
                    continue;
                }
                if k < frames {
                    v += p(k) - p(k - 1);
                    nv += 1;
                }
                if k + 1 < frames {
                    let v2 = (p(k + 1) - p(k)) / dt;
                    let v1 = if upstream_quirk { p(k) - p(k - 1) / dt } else { (p(k) - p(k - 1)) / dt };
                    a += (v2 - v1) / dt;
                    na += 1;
                }
            }
            let v = v / (nv as f64 * dt);
            ke_h += v.x * v.x + v.z * v.z;
            ke_v += v.y * v.y;
            if na > 0 {
                acc += (a / na as f64).length();
            }
        }
        let n = (frames - 1) as f64;
        out[3 * j] = (ke_h / n) as f32;
        out[3 * j + 1] = (ke_v / n) as f32;
        out[3 * j + 2] = (acc / n) as f32;
    }
    out
}

/// Z-scores each column of a row-major `rows x cols` matrix in place (constant columns become 0).
pub fn z_score_columns(m: &mut [f32], rows: usize, cols: usize) {
    for c in 0..cols {
        let mean = (0..rows).map(|r| m[r * cols + c] as f64).sum::<f64>() / rows.max(1) as f64;
        let var = (0..rows).map(|r| (m[r * cols + c] as f64 - mean).powi(2)).sum::<f64>() / rows.max(1) as f64;
        let sd = var.sqrt();
        for r in 0..rows {
            let v = &mut m[r * cols + c];
            *v = if sd > 1e-12 { ((*v as f64 - mean) / sd) as f32 } else { 0.0 };
        }
    }
}

impl KineticTable {
    pub fn compute(db: &MotionDatabase, body: &BodyFrames) -> KineticTable {
        let joints = body.body_joints();
        let dim = 3 * joints;
        let mut raw = Vec::with_capacity(db.segments.len() * dim);
        let mut pts = Vec::new();
        for s in &db.segments {
            let t = &db.takes[s.take];
            let idx = &body.body_index[t.skeleton];
            pts.clear();
            for f in s.start_frame..s.end_frame {
                let p = t.frame_positions(f);
                pts.extend(idx.iter().map(|&j| p[j]));
            }
            raw.extend(kinetic_features(&pts, joints, t.frame_time_s));
        }
        Self::from_raw(raw, dim)
    }

    pub fn from_raw(raw: Vec<f32>, dim: usize) -> KineticTable {
        let n = raw.len().checked_div(dim).unwrap_or(0);
        let mut z = raw.clone();
        z_score_columns(&mut z, n, dim);
        let mut table = KineticTable { dim, raw: PodVec(raw), z: PodVec(z), scale: 1.0 };
        // Median pairwise distance over a deterministic sample of pairs.
        let mut d = Vec::new();
        let step = (n * n / 20_000).max(1);
        let mut k = 0usize;
        for a in 0..n {
            for b in a + 1..n {
                if k % step == 0 {
                    d.push(table.euclidean(a, b));
                }
                k += 1;
            }
        }
        table.scale = crate::util::median(&d).unwrap_or(1.0).max(1e-9);
        table
    }

    pub fn row(&self, s: usize) -> &[f32] {
        &self.z[s * self.dim..(s + 1) * self.dim]
    }

    /// The dot product of two segments' z-scored features (the kinetic feedback kernel).
    pub fn dot(&self, a: usize, b: usize) -> f64 {
        self.row(a).iter().zip(self.row(b)).map(|(&x, &y)| x as f64 * y as f64).sum()
    }

    pub fn euclidean(&self, a: usize, b: usize) -> f64 {
        self.row(a).iter().zip(self.row(b)).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_motion_has_known_energy() {
        // One joint moving at 2 m/s horizontally and 1 m/s vertically: the public code's
        // "energies" are squared speeds (no 1/2), so KE_h = 4, KE_v = 1; no acceleration.
        let dt = 0.01;
        let pts: Vec<Vec3> =
            (0..20).map(|f| Vec3::new(2.0 * f as f32 * dt as f32, 1.0 * f as f32 * dt as f32, 0.0)).collect();
        let k = kinetic_features(&pts, 1, dt);
        assert!((k[0] - 4.0).abs() < 1e-3 && (k[1] - 1.0).abs() < 1e-3 && k[2].abs() < 1e-2, "{k:?}");
    }

    #[test]
    fn constant_acceleration_and_the_upstream_quirk() {
        // x = t^2 / 2 at 60 fps: acceleration 1 m/s^2 everywhere (window edges included).
        let dt = 1.0 / 60.0;
        let pts: Vec<Vec3> = (0..120).map(|f| Vec3::new((0.5 * (f as f64 * dt).powi(2)) as f32, 0.0, 0.0)).collect();
        let k = kinetic_features(&pts, 1, dt);
        assert!((k[2] - 1.0).abs() < 0.02, "{k:?}");
        // The quirk divides only p[k-1] by dt: a standing joint away from the origin then shows
        // a huge "acceleration" of about |p| (1/dt - 1) / dt.
        let still = vec![Vec3::new(1.0, 0.0, 0.0); 30];
        assert!(kinetic_features(&still, 1, dt)[2].abs() < 1e-6);
        let q = kinetic_features_with(&still, 1, dt, true)[2] as f64;
        let expect = (1.0 / dt - 1.0) / dt;
        assert!((q / expect - 1.0).abs() < 1e-3, "{q} vs {expect}");
    }
}
