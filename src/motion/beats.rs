//! Motion beats: the counts of a dance found from the motion itself (METHOD.md section 1).
//!
//! The same tracker as the music ([`crate::rhythm`]) runs on a motion novelty curve; only the
//! curve and the tempo read-out's metrical comb differ. Feet carry the count:
//!
//! 1. Foot speed: each foot joint's world position smoothed (Gaussian, 33 ms) and
//!    differentiated; the speeds summed over the feet.
//! 2. Local baseline removal: minus a centred 1 s moving average, half-wave rectified ("bursts
//!    of foot motion above the local level", the motion analogue of onset detection). Without
//!    it the tempogram of a curve with a large DC level follows the window's own shape.
//! 3. Resampled to 100 Hz (finer lag resolution than 60 fps).
//! 4. Tempo: librosa's tempogram, read out through the comb `[1, 2, 4, 8]` (beat, 2 beats,
//!    half bar, bar) inside the tempo band, with a one-octave log-normal prior centred on the
//!    band's geometric middle. The comb rules out the step rate, 3/4 of the count in salsa
//!    (steps on 1, 2, 3, pause on 4): that period never lands on the half bar or bar.
//! 5. Beats: Ellis's dynamic programme on the same curve.
//!
//! Partners (a couple dancing to the same music) are tracked on the sum of their curves, each
//! divided by its standard deviation, which gives them one beat grid. The band sets the octave
//! (the comb picks the fastest duple level inside it), so it should span at most about two
//! octaves around the expected count; pass the dataset's tempo hint.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::manifest::glob_match;
use super::skeleton::Skeleton;
use crate::rhythm::{self, BeatSettings, TempoSettings};

/// Settings of motion beat detection (`[motion.beats]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionBeatSettings {
    /// Tempo band searched when the manifest gives no hint, BPM. Default [90, 180].
    pub default_band_bpm: [f64; 2],
    /// Joints that count as feet (globs). Default `*Foot*`, `*foot*`, `*Toe*`, `*toe*`,
    /// `*Ankle*`, `*ankle*`.
    pub foot_joints: Vec<String>,
    /// Gaussian smoothing of foot positions, seconds. Default 0.033 (2 frames at 60 fps).
    pub smoothing_s: f64,
    /// Window of the moving-average baseline removed from foot speed, seconds. Default 1.0.
    pub baseline_s: f64,
    /// Rate the novelty curve is resampled to before tracking, Hz. Default 100.
    pub novelty_rate_hz: f64,
    /// Tempo estimation. `start_bpm` is replaced by the band's geometric centre. Default: as
    /// the music's, with the comb `[1, 2, 4, 8]`.
    pub tempo: TempoSettings,
    /// Beat tracking. Default: as the music's.
    pub tracker: BeatSettings,
    /// Where beats sit: `"stillness"` (default: when the feet come to rest, the landings) or
    /// `"motion"` (at the peaks of foot motion).
    pub phase: BeatPhase,
}

/// The phase of motion beats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeatPhase {
    Stillness,
    Motion,
}

impl Default for MotionBeatSettings {
    fn default() -> Self {
        Self {
            default_band_bpm: [90.0, 180.0],
            foot_joints: ["*Foot*", "*foot*", "*Toe*", "*toe*", "*Ankle*", "*ankle*"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            smoothing_s: 2.0 / 60.0,
            baseline_s: 1.0,
            novelty_rate_hz: 100.0,
            tempo: TempoSettings { comb: vec![1, 2, 4, 8], ..TempoSettings::default() },
            tracker: BeatSettings::default(),
            phase: BeatPhase::Stillness,
        }
    }
}

/// Where a take's beats came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeatSource {
    /// Detected from this take alone.
    Detected,
    /// Detected from this take together with its partners.
    Partners,
    /// Read from a sidecar beats file.
    Sidecar,
}

/// One dancer's motion, as the detector sees it.
pub struct Dancer<'a> {
    pub skeleton: &'a Skeleton,
    /// World positions, metres, Y up, frame-major.
    pub positions: &'a [Vec3],
    pub frames: usize,
    /// W(f).
    pub intensity: &'a [f32],
}

/// Tempo and beats of a take.
#[derive(Clone, Debug, PartialEq)]
pub struct BeatResult {
    pub tempo_bpm: f64,
    /// Seconds from the first kept frame.
    pub beats_s: Vec<f64>,
    pub source: BeatSource,
}

/// Beats from a sidecar file; the tempo is the median beat interval's.
pub fn from_sidecar(beats_s: Vec<f64>, frames: usize, frame_time_s: f64) -> Result<BeatResult, super::MotionError> {
    let duration = frames as f64 * frame_time_s;
    let beats: Vec<f64> = beats_s.into_iter().filter(|&t| t < duration).collect();
    if beats.len() < 2 {
        return Err(super::MotionError::Beats("the beats file holds fewer than two beats inside the take".into()));
    }
    let gaps: Vec<f64> = beats.windows(2).map(|w| w[1] - w[0]).collect();
    let median = crate::util::median(&gaps).unwrap_or(0.5);
    Ok(BeatResult { tempo_bpm: 60.0 / median, beats_s: beats, source: BeatSource::Sidecar })
}

/// Gaussian smoothing with sigma in samples (truncated at 4 sigma, edges replicated).
pub fn gaussian_smooth(x: &[f64], sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 || x.is_empty() {
        return x.to_vec();
    }
    let r = (4.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-r..=r).map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp()).collect();
    let total: f64 = kernel.iter().sum();
    let n = x.len() as i64;
    (0..n)
        .map(|i| {
            kernel.iter().enumerate().map(|(k, kv)| kv * x[(i + k as i64 - r).clamp(0, n - 1) as usize]).sum::<f64>()
                / total
        })
        .collect()
}

/// Centred moving average over `w` samples (`w/2` before, the rest after), edges replicated.
fn moving_average(x: &[f64], w: usize) -> Vec<f64> {
    let n = x.len() as i64;
    if n == 0 || w <= 1 {
        return x.to_vec();
    }
    let before = (w / 2) as i64;
    let after = w as i64 - before - 1;
    let at = |i: i64| x[i.clamp(0, n - 1) as usize];
    let mut sum: f64 = (-before..=after).map(at).sum();
    let mut out = Vec::with_capacity(x.len());
    for i in 0..n {
        out.push(sum / w as f64);
        sum += at(i + after + 1) - at(i - before);
    }
    out
}

/// Linear resampling of a curve from `rate_in` to `rate_out` samples per second.
fn resample_linear(x: &[f64], rate_in: f64, rate_out: f64) -> Vec<f64> {
    if x.len() < 2 {
        return x.to_vec();
    }
    let duration = (x.len() - 1) as f64 / rate_in;
    let m = (duration * rate_out + 1e-9).floor() as usize + 1;
    (0..m)
        .map(|k| {
            let f = k as f64 / rate_out * rate_in;
            let i = (f.floor() as usize).min(x.len() - 2);
            let u = f - i as f64;
            x[i] * (1.0 - u) + x[i + 1] * u
        })
        .collect()
}

/// The two novelty curves of one dancer at the motion's frame rate, from the summed smoothed
/// foot speed s and its local (1 s) mean b: `motion = max(0, s - b)` (bursts of foot motion,
/// for the tempo) and `stillness = max(0, b - s)` (the feet at rest: landings, for the beat
/// phase). Falls back to all joints when no foot joint is found.
pub fn novelty(d: &Dancer, frame_time_s: f64, settings: &MotionBeatSettings) -> (Vec<f64>, Vec<f64>) {
    let nj = d.skeleton.num_joints();
    let frames = d.frames;
    let sigma = settings.smoothing_s / frame_time_s;
    let mut feet: Vec<usize> = d
        .skeleton
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| settings.foot_joints.iter().any(|p| glob_match(p, &j.name)))
        .map(|(i, _)| i)
        .collect();
    if feet.is_empty() {
        feet = (0..nj).collect();
    }
    let mut speed = vec![0.0f64; frames];
    for &j in &feet {
        let smooth: Vec<[f64; 3]> = {
            let axis = |k: usize| {
                gaussian_smooth(&(0..frames).map(|f| d.positions[f * nj + j][k] as f64).collect::<Vec<_>>(), sigma)
            };
            let (x, y, z) = (axis(0), axis(1), axis(2));
            (0..frames).map(|f| [x[f], y[f], z[f]]).collect()
        };
        for f in 0..frames {
            let (a, b, span) = if f == 0 {
                (0, 1.min(frames - 1), 1.0)
            } else if f + 1 == frames {
                (f - 1, f, 1.0)
            } else {
                (f - 1, f + 1, 2.0)
            };
            let v: f64 =
                (0..3).map(|k| (smooth[b][k] - smooth[a][k]).powi(2)).sum::<f64>().sqrt() / (span * frame_time_s);
            speed[f] += v;
        }
    }
    let w = ((settings.baseline_s / frame_time_s).round() as usize).max(1);
    let base = moving_average(&speed, w);
    let motion = speed.iter().zip(&base).map(|(s, b)| (s - b).max(0.0)).collect();
    let stillness = speed.iter().zip(&base).map(|(s, b)| (b - s).max(0.0)).collect();
    (motion, stillness)
}

/// Detects tempo and beats for one take or a group of partners (same frame time and world).
pub fn detect(
    dancers: &[Dancer],
    frame_time_s: f64,
    band_bpm: [f64; 2],
    settings: &MotionBeatSettings,
) -> Result<BeatResult, super::MotionError> {
    detect_with(dancers, frame_time_s, band_bpm, None, settings)
}

/// [`detect`] at a tempo known beforehand (a dance warped onto music of that tempo): only the
/// beats' phase comes from the motion, and the tempogram is skipped.
pub fn detect_at_tempo(
    dancers: &[Dancer],
    frame_time_s: f64,
    bpm: f64,
    settings: &MotionBeatSettings,
) -> Result<BeatResult, super::MotionError> {
    detect_with(dancers, frame_time_s, [bpm, bpm], Some(bpm), settings)
}

fn detect_with(
    dancers: &[Dancer],
    frame_time_s: f64,
    band_bpm: [f64; 2],
    known_bpm: Option<f64>,
    settings: &MotionBeatSettings,
) -> Result<BeatResult, super::MotionError> {
    let frames = dancers.iter().map(|d| d.frames).min().unwrap_or(0);
    let min_s = 2.0 * 4.0 * 60.0 / band_bpm[0];
    if (frames as f64) * frame_time_s < min_s {
        return Err(super::MotionError::Beats(format!(
            "too short for beat detection: {:.2} s (at least {min_s:.1} s, two bars at the slowest tempo)",
            frames as f64 * frame_time_s
        )));
    }
    let mut motion = vec![0.0f64; frames];
    let mut still = vec![0.0f64; frames];
    let add = |acc: &mut [f64], v: &[f64]| {
        let sd = crate::util::std_dev(&v[..frames]);
        if sd > 0.0 {
            for (c, x) in acc.iter_mut().zip(v) {
                *c += x / sd;
            }
        }
    };
    for d in dancers {
        let (m, s) = novelty(d, frame_time_s, settings);
        add(&mut motion, &m);
        add(&mut still, &s);
    }
    if !motion.iter().any(|&v| v > 0.0) {
        return Err(super::MotionError::Beats("the feet never move: no beats to find".into()));
    }
    let rate = settings.novelty_rate_hz;
    let motion = resample_linear(&motion, 1.0 / frame_time_s, rate);
    let bpm = known_bpm.unwrap_or_else(|| {
        let tempo = TempoSettings { start_bpm: (band_bpm[0] * band_bpm[1]).sqrt(), ..settings.tempo.clone() };
        rhythm::estimate_tempo(&motion, rate, &tempo, Some((band_bpm[0], band_bpm[1]))).bpm
    });
    let phase_curve = match settings.phase {
        BeatPhase::Stillness => resample_linear(&still, 1.0 / frame_time_s, rate),
        BeatPhase::Motion => motion,
    };
    let beats = rhythm::track_beats(&phase_curve, rate, bpm, &settings.tracker);
    if beats.len() < 2 {
        return Err(super::MotionError::Beats("fewer than two beats found".into()));
    }
    Ok(BeatResult {
        tempo_bpm: bpm,
        beats_s: beats.iter().map(|&b| b as f64 / rate).collect(),
        source: if dancers.len() > 1 { BeatSource::Partners } else { BeatSource::Detected },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_of_a_ramp() {
        let x: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let m = moving_average(&x, 3);
        assert!((m[5] - 5.0).abs() < 1e-12);
        assert!((m[0] - (0.0 + 0.0 + 1.0) / 3.0).abs() < 1e-12);
    }

    #[test]
    fn resampling_keeps_the_span() {
        let x: Vec<f64> = (0..61).map(|i| i as f64).collect();
        let y = resample_linear(&x, 60.0, 100.0);
        assert_eq!(y.len(), 101);
        assert!((y[50] - 30.0).abs() < 1e-9);
    }
}
