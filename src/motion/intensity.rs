//! Motion intensity, paper Eq. 2: `W(f) = sum_i alpha_i * |x_i'(f)|`, joint speeds in m/s by
//! central differences, with per-joint weights alpha.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::manifest::glob_match;
use super::skeleton::Skeleton;

/// How the per-joint weights alpha are chosen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntensitySettings {
    /// Explicit weights by joint name; they win over everything else. Default: none.
    pub joint_weights: BTreeMap<String, f64>,
    /// Joints whose name matches one of these globs get weight 0 (fingers, eyes). Default:
    /// `*Thumb*`, `*Index*`, `*Mid1`, `*Mid2`, `*Mid3`, `*Ring*`, `*Pinky*`, `*Finger*`, `*Eye*`,
    /// `*eye*`.
    pub zero_weight_joints: Vec<String>,
    /// Every other joint gets this weight if its channels change at some frame, else 0.
    /// Default 1.0.
    pub moving_joint_weight: f64,
}

impl Default for IntensitySettings {
    fn default() -> Self {
        Self {
            joint_weights: BTreeMap::new(),
            zero_weight_joints: [
                "*Thumb*", "*Index*", "*Mid1", "*Mid2", "*Mid3", "*Ring*", "*Pinky*", "*Finger*", "*Eye*", "*eye*",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            moving_joint_weight: 1.0,
        }
    }
}

impl IntensitySettings {
    /// alpha for each joint of `skeleton`, given which joints move anywhere in the database.
    pub fn weights(&self, skeleton: &Skeleton, moving: &[bool]) -> Vec<f64> {
        skeleton
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                if let Some(&w) = self.joint_weights.get(&joint.name) {
                    w
                } else if self.zero_weight_joints.iter().any(|p| glob_match(p, &joint.name)) || !moving[j] {
                    0.0
                } else {
                    self.moving_joint_weight
                }
            })
            .collect()
    }
}

/// Speed of every joint at every frame (m/s), central differences (one-sided at the ends).
pub fn joint_speeds(positions: &[Vec3], joints: usize, frame_time_s: f64) -> Vec<f32> {
    let frames = positions.len().checked_div(joints).unwrap_or(0);
    let mut out = vec![0.0f32; frames * joints];
    if frames < 2 {
        return out;
    }
    let dt = frame_time_s as f32;
    for f in 0..frames {
        let (a, b, span) = if f == 0 {
            (0, 1, 1.0)
        } else if f == frames - 1 {
            (frames - 2, frames - 1, 1.0)
        } else {
            (f - 1, f + 1, 2.0)
        };
        for j in 0..joints {
            let v = (positions[b * joints + j] - positions[a * joints + j]) / (span * dt);
            out[f * joints + j] = v.length();
        }
    }
    out
}

/// W(f) for every frame.
pub fn intensity(positions: &[Vec3], joints: usize, frame_time_s: f64, alpha: &[f64]) -> Vec<f32> {
    let speeds = joint_speeds(positions, joints, frame_time_s);
    let frames = positions.len().checked_div(joints).unwrap_or(0);
    (0..frames)
        .map(|f| {
            let row = &speeds[f * joints..(f + 1) * joints];
            row.iter().zip(alpha).map(|(&s, &a)| s as f64 * a).sum::<f64>() as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_gives_exact_speed() {
        // Two joints: one moving at 2 m/s along x, one still.
        let dt = 0.01;
        let positions: Vec<Vec3> =
            (0..10).flat_map(|f| [Vec3::new(2.0 * f as f32 * dt as f32, 0.0, 0.0), Vec3::ONE]).collect();
        let w = intensity(&positions, 2, dt, &[1.5, 1.0]);
        for v in w {
            assert!((v - 3.0).abs() < 1e-4, "{v}");
        }
    }
}
