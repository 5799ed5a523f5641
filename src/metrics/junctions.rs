//! Junction quality, per junction: the jump in joint angular velocity across a junction,
//! against the database's own frame-to-frame distribution of the same quantity.
//!
//! Both sides are measured the same way, at one frame rate (`metrics.jump_fps`, rotations
//! slerped between source frames):
//! 1. the angular velocity of every rotating joint between frames f and f+1,
//!    `w_f = 2 log(q_f^-1 q_{f+1}) / dt` (rad/s, in the joint's parent frame);
//! 2. the jump at frame f, `J_f = sqrt(mean_j |w_f - w_{f-1}|^2)` over the joints (rad/s);
//! 3. the statistic of a frame is the largest `J` within `metrics.jump_window_s` on either side
//!    (a blended junction spreads its change over the blend; the worst frame counts).
//!
//! The database's distribution is that statistic at every frame of every take; a junction
//! "jumps" when its statistic exceeds the database's 99th percentile, which 1 % of the
//! database's own frames do by construction.

use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::motion::MotionDatabase;
use crate::motion::skeleton::{Channel, Skeleton};

/// Joints with a rotation channel.
fn rotating(skeleton: &Skeleton) -> Vec<usize> {
    skeleton
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.channels.iter().any(|c| matches!(c, Channel::Rotation(_))))
        .map(|(i, _)| i)
        .collect()
}

/// Local rotations of the given joints at `fps`, slerped between source frames.
fn rotations_at(
    skeleton: &Skeleton,
    joints: &[usize],
    channels: &[f32],
    frames: usize,
    frame_time_s: f64,
    fps: f64,
) -> Vec<Vec<DQuat>> {
    let nc = skeleton.num_channels;
    if frames == 0 || nc == 0 {
        return Vec::new();
    }
    let at = |f: usize| -> Vec<DQuat> {
        let frame = &channels[f * nc..(f + 1) * nc];
        joints.iter().map(|&j| crate::motion::skeleton::local_transform(&skeleton.joints[j], frame).1).collect()
    };
    let duration = (frames - 1) as f64 * frame_time_s;
    let out_frames = (duration * fps).floor() as usize + 1;
    let mut cache: Option<(usize, Vec<DQuat>, Vec<DQuat>)> = None;
    (0..out_frames)
        .map(|k| {
            let f = (k as f64 / fps / frame_time_s).clamp(0.0, (frames - 1) as f64);
            let f0 = (f.floor() as usize).min(frames - 1);
            let f1 = (f0 + 1).min(frames - 1);
            let u = f - f0 as f64;
            if cache.as_ref().is_none_or(|c| c.0 != f0) {
                cache = Some((f0, at(f0), at(f1)));
            }
            let (_, a, b) = cache.as_ref().expect("set above");
            if u < 1e-9 { a.clone() } else { a.iter().zip(b).map(|(x, y)| x.slerp(*y, u)).collect() }
        })
        .collect()
}

/// `J_f` at every frame (0 at the first two and the last), rad/s.
pub fn jumps(rotations: &[Vec<DQuat>], fps: f64) -> Vec<f64> {
    let n = rotations.len();
    let mut out = vec![0.0; n];
    if n < 3 {
        return out;
    }
    let omega = |f: usize| -> Vec<DVec3> {
        rotations[f]
            .iter()
            .zip(&rotations[f + 1])
            .map(|(a, b)| crate::motion::skeleton::rotation_vector(a.inverse() * *b) * fps)
            .collect()
    };
    let mut prev = omega(0);
    for (f, o) in out.iter_mut().enumerate().take(n - 1).skip(1) {
        let w = omega(f);
        let joints = w.len().max(1) as f64;
        *o = (w.iter().zip(&prev).map(|(a, b)| (*a - *b).length_squared()).sum::<f64>() / joints).sqrt();
        prev = w;
    }
    out
}

/// The largest value within `h` frames on either side of every frame.
pub fn window_max(v: &[f64], h: usize) -> Vec<f64> {
    (0..v.len()).map(|i| v[i.saturating_sub(h)..(i + h + 1).min(v.len())].iter().copied().fold(0.0, f64::max)).collect()
}

/// Settings of the measure, with the frames they come to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JumpSetting {
    pub fps: f64,
    pub window_s: f64,
}

impl JumpSetting {
    fn half_frames(&self) -> usize {
        (self.window_s * self.fps).round().max(1.0) as usize
    }

    /// The per-frame statistic of a channel array (see the module doc).
    pub fn statistic(&self, skeleton: &Skeleton, channels: &[f32], frames: usize, frame_time_s: f64) -> Vec<f64> {
        let joints = rotating(skeleton);
        let rot = rotations_at(skeleton, &joints, channels, frames, frame_time_s, self.fps);
        window_max(&jumps(&rot, self.fps), self.half_frames())
    }
}

/// The database's own distribution of the statistic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JumpReference {
    pub setting: JumpSetting,
    /// Frames the distribution holds (every frame of every take, past the edges).
    pub frames: usize,
    pub p50: f64,
    pub p99: f64,
}

impl JumpReference {
    pub fn of(db: &MotionDatabase, setting: JumpSetting) -> JumpReference {
        let h = setting.half_frames();
        let mut all: Vec<f64> = Vec::new();
        for t in &db.takes {
            let s = setting.statistic(&db.skeletons[t.skeleton], &t.channels, t.frames, t.frame_time_s);
            // The edges have no velocity on one side.
            if s.len() > 2 * h + 2 {
                all.extend_from_slice(&s[h + 1..s.len() - h - 1]);
            }
        }
        all.sort_by(f64::total_cmp);
        let q = |p: f64| if all.is_empty() { f64::NAN } else { all[((all.len() - 1) as f64 * p).round() as usize] };
        JumpReference { setting, frames: all.len(), p50: q(0.5), p99: q(0.99) }
    }
}

/// The statistic at each junction of a dance (its junction frames, at the dance's rate).
pub fn dance_junction_jumps(dance: &crate::synthesis::Dance, setting: JumpSetting) -> Vec<f64> {
    let s = setting.statistic(&dance.skeleton, &dance.channels, dance.frames, dance.frame_time_s);
    dance
        .junction_frames
        .iter()
        .map(|&f| {
            let k = ((f as f64 * dance.frame_time_s * setting.fps).round() as usize).min(s.len().saturating_sub(1));
            s.get(k).copied().unwrap_or(f64::NAN)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_turn_has_no_jump_and_a_change_of_speed_has_one() {
        let fps = 60.0;
        let steady: Vec<Vec<DQuat>> = (0..20).map(|f| vec![DQuat::from_rotation_y(0.05 * f as f64)]).collect();
        assert!(jumps(&steady, fps).iter().all(|&j| j < 1e-9));
        // Speed doubles at frame 10: |w| goes from 3 to 6 rad/s.
        let change: Vec<Vec<DQuat>> = (0..20)
            .map(|f| vec![DQuat::from_rotation_y(if f <= 10 { 0.05 * f as f64 } else { 0.5 + 0.1 * (f - 10) as f64 })])
            .collect();
        let j = jumps(&change, fps);
        assert!((j[10] - 3.0).abs() < 1e-6, "{}", j[10]);
        assert!(j.iter().enumerate().all(|(f, &v)| f == 10 || v < 1e-9));
        assert_eq!(window_max(&j, 2)[8], j[10]);
        assert!(window_max(&j, 2)[7] < 1e-9);
    }
}
