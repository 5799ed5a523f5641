//! The body the measures read: the 19 parts of a [`JointMap`] (see [`crate::motion::joint_map`])
//! placed by forward kinematics.

use glam::Vec3;

pub use crate::motion::joint_map::{JointMap, PARTS, Parts, point_names};
use crate::motion::skeleton::{PointRef, Skeleton, UpAxis, forward_kinematics_points};

/// A motion as the measures read it: the joint map's 19 parts per frame ([`PARTS`] order),
/// world metres, Y up.
#[derive(Clone, Debug)]
pub struct Body {
    /// `frames * stride`.
    pub points: Vec<Vec3>,
    pub stride: usize,
    pub frames: usize,
    pub frame_time_s: f64,
    pub parts: Parts,
}

impl Body {
    /// Places the parts by forward kinematics from channel values (file units, degrees),
    /// walking only the joints they hang from.
    pub fn from_channels(
        skeleton: &Skeleton,
        channels: &[f32],
        frames: usize,
        frame_time_s: f64,
        unit_scale: f64,
        up: UpAxis,
        map: &JointMap,
    ) -> Result<Body, crate::motion::MotionError> {
        let found = map.resolve(skeleton)?;
        let nj = skeleton.num_joints();
        let ends: Vec<usize> = (0..nj).filter(|&j| skeleton.joints[j].end_site.is_some()).collect();
        let refs: Vec<PointRef> = found
            .all()
            .iter()
            .map(|&p| if p < nj { PointRef::Joint(p) } else { PointRef::EndSite(ends[p - nj]) })
            .collect();
        let points = forward_kinematics_points(skeleton, channels, frames, unit_scale, up, &refs);
        Ok(Body { points, stride: PARTS.len(), frames, frame_time_s, parts: Parts::in_order() })
    }

    #[inline]
    pub fn at(&self, frame: usize, point: usize) -> Vec3 {
        self.points[frame * self.stride + point]
    }

    /// The parts' positions (`frames x 19`, [`PARTS`] order).
    pub fn part_positions(&self) -> Vec<Vec3> {
        let idx = self.parts.all();
        (0..self.frames).flat_map(|f| idx.iter().map(move |&p| self.at(f, p))).collect()
    }

    /// Frames `[start, end)` as a body of their own.
    pub fn slice(&self, start: usize, end: usize) -> Body {
        Body {
            points: self.points[start * self.stride..end * self.stride].to_vec(),
            stride: self.stride,
            frames: end - start,
            frame_time_s: self.frame_time_s,
            parts: self.parts.clone(),
        }
    }

    /// The same motion sampled at `fps` (linear interpolation between frames).
    pub fn resampled(&self, fps: f64) -> Body {
        // Frame times in BVH headers are rounded (0.0333333): a rate within 1e-4 is the same.
        if self.frames < 2 || (fps * self.frame_time_s - 1.0).abs() < 1e-4 {
            return self.clone();
        }
        let duration = (self.frames - 1) as f64 * self.frame_time_s;
        let n = (duration * fps + 1e-6).floor() as usize + 1;
        let mut points = Vec::with_capacity(n * self.stride);
        for k in 0..n {
            let x = (k as f64 / fps / self.frame_time_s).min((self.frames - 1) as f64);
            let f0 = x.floor() as usize;
            let f1 = (f0 + 1).min(self.frames - 1);
            let w = (x - f0 as f64) as f32;
            for p in 0..self.stride {
                points.push(self.at(f0, p).lerp(self.at(f1, p), w));
            }
        }
        Body { points, stride: self.stride, frames: n, frame_time_s: 1.0 / fps, parts: self.parts.clone() }
    }
}
