//! Beat Align Score in the two directions papers use, each with its own motion-beat detector as
//! the public code has it:
//!
//! - motion to music (AIST++/FACT, Li et al. 2021): motion beats are the frames where the summed
//!   joint speed is lower than at every frame within `fact_extrema_order_s` on both sides (their
//!   `argrelextrema(order=10)` at 60 fps); the score averages, over motion beats,
//!   `exp(-d^2 / (2 sigma^2))` with `d` the distance to the nearest music beat;
//! - music to motion (Bailando, Li et al. 2022, used by EDGE-era papers): the mean joint speed
//!   is smoothed with a Gaussian (`bailando_smoothing_s`, their 5 frames; scipy's reflecting
//!   edges), motion beats are its strict local minima, and the score averages over music beats.
//!
//! Speeds are of the joint map's 19 parts (a skeleton-independent body, like SMPL's joints).
//! Times are seconds; sigma is given in seconds (0.05 s = their 3 frames at 60 fps).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Mean over `from` of exp(-d^2 / (2 sigma^2)), d = distance to the nearest time in `to`;
/// 0 when either list is empty.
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
                d = d.min(sorted[i] - t);
            }
            if i > 0 {
                d = d.min(t - sorted[i - 1]);
            }
            (-d * d / (2.0 * sigma_s * sigma_s)).exp()
        })
        .sum();
    total / from.len() as f64
}

/// Per-frame speed of a `frames x joints` motion: `sum` or mean over joints of the displacement
/// from the previous frame (frame 0 gets 0 when `leading_zero`, else the list starts at the
/// step 0 -> 1), per frame (not per second: minima do not depend on the unit).
fn joint_speed(positions: &[Vec3], joints: usize, mean: bool, leading_zero: bool) -> Vec<f64> {
    let frames = positions.len().checked_div(joints).unwrap_or(0);
    let mut v = Vec::with_capacity(frames);
    if leading_zero && frames > 0 {
        v.push(0.0);
    }
    for f in 1..frames {
        let s: f64 =
            (0..joints).map(|j| (positions[f * joints + j] - positions[(f - 1) * joints + j]).length() as f64).sum();
        v.push(if mean { s / joints as f64 } else { s });
    }
    v
}

/// Indices `i` with `x[i]` below every `x[i +- k]`, k = 1..=order (indices clipped to the ends,
/// so the first and last samples never qualify): scipy's `argrelextrema(x, np.less, order)`.
pub fn strict_minima(x: &[f64], order: usize) -> Vec<usize> {
    let n = x.len();
    if n == 0 {
        return vec![];
    }
    let order = order.max(1);
    (0..n).filter(|&i| (1..=order).all(|k| x[i] < x[i.saturating_sub(k)] && x[i] < x[(i + k).min(n - 1)])).collect()
}

/// Gaussian smoothing with scipy's `gaussian_filter1d` defaults (reflecting edges, truncated at
/// 4 sigma).
pub fn gaussian_reflect(x: &[f64], sigma: f64) -> Vec<f64> {
    let n = x.len() as i64;
    if sigma <= 0.0 || n == 0 {
        return x.to_vec();
    }
    let r = (4.0 * sigma + 0.5) as i64;
    let kernel: Vec<f64> = (-r..=r).map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp()).collect();
    let total: f64 = kernel.iter().sum();
    let reflect = |mut i: i64| {
        // Half-sample symmetric: ... x1 x0 | x0 x1 ... x(n-1) | x(n-1) x(n-2) ...
        let period = 2 * n;
        i = i.rem_euclid(period);
        if i >= n {
            i = period - 1 - i;
        }
        i as usize
    };
    (0..n)
        .map(|i| kernel.iter().enumerate().map(|(k, w)| w * x[reflect(i + k as i64 - r)]).sum::<f64>() / total)
        .collect()
}

/// FACT's motion beats (seconds from frame 0): strict minima of the summed joint speed over
/// `order_s` on each side.
pub fn fact_motion_beats(positions: &[Vec3], joints: usize, frame_time_s: f64, order_s: f64) -> Vec<f64> {
    let env = joint_speed(positions, joints, false, true);
    let order = (order_s / frame_time_s).round() as usize;
    strict_minima(&env, order).into_iter().map(|i| i as f64 * frame_time_s).collect()
}

/// Bailando's motion beats (seconds from frame 0): strict local minima of the mean joint speed
/// smoothed over `smoothing_s`.
pub fn bailando_motion_beats(positions: &[Vec3], joints: usize, frame_time_s: f64, smoothing_s: f64) -> Vec<f64> {
    let v = joint_speed(positions, joints, true, false);
    let s = gaussian_reflect(&v, smoothing_s / frame_time_s);
    strict_minima(&s, 1).into_iter().map(|i| i as f64 * frame_time_s).collect()
}

/// Beat alignment of a dance with its beats, both directions, with what each was measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeatAlignment {
    /// Music beats to the nearest motion beat (Bailando's BAS).
    pub music_to_motion: f64,
    /// Motion beats to the nearest music beat (AIST++/FACT's Beat Align Score).
    pub motion_to_music: f64,
    pub sigma_s: f64,
    /// Music beats inside the dance's span.
    pub music_beats: usize,
    /// Motion beats found by FACT's detector (the motion-to-music score's).
    pub motion_beats: usize,
    /// Motion beats found by Bailando's detector (the music-to-motion score's).
    pub motion_beats_bailando: usize,
}

/// The settings the two scores read.
#[derive(Clone, Copy, Debug)]
pub struct BeatAlignSettings {
    pub sigma_s: f64,
    pub fact_extrema_order_s: f64,
    pub bailando_smoothing_s: f64,
}

/// Beat Align Scores of a motion (`frames x joints` positions, frame 0 at music time `start_s`)
/// against music beats (music time); beats outside the motion's span are left out.
pub fn beat_alignment(
    positions: &[Vec3],
    joints: usize,
    frame_time_s: f64,
    start_s: f64,
    beats_s: &[f64],
    s: &BeatAlignSettings,
) -> BeatAlignment {
    let frames = positions.len() / joints.max(1);
    let end_s = start_s + frames as f64 * frame_time_s;
    let shift = |v: Vec<f64>| v.into_iter().map(|t| t + start_s).collect::<Vec<f64>>();
    let fact = shift(fact_motion_beats(positions, joints, frame_time_s, s.fact_extrema_order_s));
    let bailando = shift(bailando_motion_beats(positions, joints, frame_time_s, s.bailando_smoothing_s));
    let music: Vec<f64> = beats_s.iter().copied().filter(|&t| t >= start_s && t < end_s).collect();
    BeatAlignment {
        music_to_motion: align_score(&music, &bailando, s.sigma_s),
        motion_to_music: align_score(&fact, &music, s.sigma_s),
        sigma_s: s.sigma_s,
        music_beats: music.len(),
        motion_beats: fact.len(),
        motion_beats_bailando: bailando.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn align_score_perfect_shifted_and_empty() {
        let beats: Vec<f64> = (0..20).map(|i| i as f64 * 0.5).collect();
        assert!((align_score(&beats, &beats, 0.05) - 1.0).abs() < 1e-12);
        let off: Vec<f64> = beats.iter().map(|t| t + 0.05).collect();
        assert!((align_score(&beats, &off, 0.05) - (-0.5f64).exp()).abs() < 1e-9);
        assert_eq!(align_score(&[], &beats, 0.05), 0.0);
    }

    #[test]
    fn strict_minima_follow_scipy() {
        // scipy.signal.argrelextrema(np.array(x), np.less, order=2) -> [2, 6]
        let x = [5.0, 3.0, 1.0, 2.0, 4.0, 3.0, 0.0, 1.0, 1.0];
        assert_eq!(strict_minima(&x, 2), vec![2, 6]);
        // Plateaus are not strict minima; the ends never count.
        assert_eq!(strict_minima(&[0.0, 1.0, 1.0, 2.0, 0.0], 1), Vec::<usize>::new());
    }

    #[test]
    fn gaussian_reflect_keeps_a_constant_and_its_mass() {
        let c = gaussian_reflect(&[2.0; 30], 5.0);
        assert!(c.iter().all(|v| (v - 2.0).abs() < 1e-12));
        let mut spike = vec![0.0; 101];
        spike[50] = 1.0;
        let s = gaussian_reflect(&spike, 3.0);
        assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!((s[47] - s[53]).abs() < 1e-12 && s[50] > s[49]);
    }
}
