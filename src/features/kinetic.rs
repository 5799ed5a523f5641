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

/// Kinetic features of a motion given as world positions (`frames x joints`), metres.
pub fn kinetic_features(positions: &[Vec3], joints: usize, frame_time_s: f64) -> Vec<f32> {
    let frames = if joints == 0 { 0 } else { positions.len() / joints };
    let mut out = vec![0.0f32; 3 * joints];
    if frames < 3 {
        return out;
    }
    let dt = frame_time_s as f32;
    for j in 0..joints {
        let p = |f: usize| positions[f * joints + j];
        let mut ke_h = 0.0f64;
        let mut ke_v = 0.0f64;
        let mut acc = 0.0f64;
        for f in 1..frames - 1 {
            let v = (p(f + 1) - p(f - 1)) / (2.0 * dt);
            let a = (p(f + 1) - 2.0 * p(f) + p(f - 1)) / (dt * dt);
            ke_h += 0.5 * (v.x * v.x + v.z * v.z) as f64;
            ke_v += 0.5 * (v.y * v.y) as f64;
            acc += a.length() as f64;
        }
        let n = (frames - 2) as f64;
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
        let n = if dim == 0 { 0 } else { raw.len() / dim };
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

    pub fn euclidean(&self, a: usize, b: usize) -> f64 {
        self.row(a).iter().zip(self.row(b)).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
    }

    pub fn feedback_vectors(&self) -> (Vec<f32>, usize) {
        (self.z.0.clone(), self.dim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_motion_has_known_energy() {
        // One joint moving at 2 m/s horizontally and 1 m/s vertically: KE_h = 2, KE_v = 0.5, a = 0.
        let dt = 0.01;
        let pts: Vec<Vec3> = (0..20).map(|f| Vec3::new(2.0 * f as f32 * dt as f32, 1.0 * f as f32 * dt as f32, 0.0)).collect();
        let k = kinetic_features(&pts, 1, dt);
        assert!((k[0] - 2.0).abs() < 1e-3 && (k[1] - 0.5).abs() < 1e-3 && k[2].abs() < 1e-2, "{k:?}");
    }
}
