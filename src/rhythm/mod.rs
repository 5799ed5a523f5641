//! The one beat tracker, shared by music and motion: tempo from an autocorrelation tempogram with a
//! log-normal prior, then Ellis's (2007) dynamic-programming beat tracker.
//!
//! Both stages follow librosa 0.11 step for step (`librosa.feature.tempo`, `librosa.beat`), so
//! that the music analysis can be checked against librosa's numbers. What differs between music
//! and motion is only the novelty curve fed in, its frame rate, and the tempo band.

use realfft::RealFftPlanner;
use serde::{Deserialize, Serialize};

/// Settings of the tempo estimator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TempoSettings {
    /// Centre of the log-normal tempo prior, BPM. Default 120 (librosa's `start_bpm`).
    pub start_bpm: f64,
    /// Width of the prior in octaves. Default 1.0 (librosa's `std_bpm`).
    pub std_octaves: f64,
    /// Length of the autocorrelation window, seconds. Default 8.0 (librosa's `ac_size`).
    pub window_s: f64,
    /// Tempi above this are never chosen, BPM. Default 320.
    pub max_bpm: f64,
    /// Metrical comb: the evidence for a beat period L is the mean of the tempogram at
    /// `k * L` for each k listed. Default `[1]` (librosa: the beat lag alone). Dance motion uses
    /// `[1, 2, 4, 8]` (beat, 2 beats, half bar, bar): a period counts as the beat when the
    /// motion also repeats at 2, 4 and 8 times it, which rules out the 3:4 step-rate error.
    pub comb: Vec<usize>,
    /// Refine the winning lag by a parabola through its neighbours' scores. Default false
    /// (librosa reads the integer lag).
    pub refine: bool,
}

impl Default for TempoSettings {
    fn default() -> Self {
        Self { start_bpm: 120.0, std_octaves: 1.0, window_s: 8.0, max_bpm: 320.0, comb: vec![1], refine: false }
    }
}

/// The outcome of tempo estimation, with what a plot of it needs.
#[derive(Clone, Debug, PartialEq)]
pub struct TempoEstimate {
    pub bpm: f64,
    /// Mean normalised autocorrelation per lag (lag 0 first), the time-averaged tempogram.
    pub tempogram_mean: Vec<f64>,
    /// The prior-weighted score per lag (what the argmax runs over); -inf where excluded.
    pub score: Vec<f64>,
}

/// BPM of lag `k` frames at `frame_rate` frames per second.
pub fn lag_to_bpm(lag: usize, frame_rate: f64) -> f64 {
    if lag == 0 { f64::INFINITY } else { 60.0 * frame_rate / lag as f64 }
}

/// Length of the autocorrelation window in frames, as librosa's `time_to_frames` rounds it.
pub fn window_frames(window_s: f64, frame_rate: f64) -> usize {
    ((window_s * frame_rate) + 1e-9).floor().max(2.0) as usize
}

/// The time-averaged autocorrelation tempogram of a novelty curve (librosa's `tempogram` with
/// `center=True`, a Hann window, per-frame max normalisation, then the mean over frames).
pub fn tempogram_mean(novelty: &[f64], win: usize) -> Vec<f64> {
    tempogram_mean_on(novelty, win, 1)
}

/// [`tempogram_mean`] on `threads` threads (1 or 2): a second thread computes the later half of
/// the frames' autocorrelations while this one computes the first half, and this one then adds
/// them in frame order, so the result is the one-thread result bit for bit.
pub fn tempogram_mean_on(novelty: &[f64], win: usize, threads: usize) -> Vec<f64> {
    let n = novelty.len();
    let mut mean = vec![0.0f64; win];
    if n == 0 || win < 2 {
        return mean;
    }
    let half = win / 2;
    // Padding with linear ramps to zero at both ends (numpy's `linear_ramp`).
    let mut padded = Vec::with_capacity(n + 2 * half);
    let first = novelty[0];
    let last = novelty[n - 1];
    for i in 0..half {
        padded.push(first * i as f64 / half as f64);
    }
    padded.extend_from_slice(novelty);
    for i in 0..half {
        padded.push(last * (half - i) as f64 / half as f64);
    }
    let padded32: Vec<f32> = padded.iter().map(|&v| v as f32).collect();
    let mut acc = vec![0.0f64; win];
    // The second thread takes a little less than half: this one also adds its frames.
    let split = if threads >= 2 && n >= 512 { n / 2 + n / 32 } else { n };
    std::thread::scope(|scope| {
        let later = (split < n).then(|| {
            let padded32 = &padded32;
            scope.spawn(move || {
                let mut ac = Autocorrelation::new(win);
                let mut cols = vec![0.0f64; (n - split) * win];
                let mut done = vec![false; n - split];
                for t in split..n {
                    let row = &mut cols[(t - split) * win..(t - split + 1) * win];
                    done[t - split] = ac.normalised(&padded32[t..t + win], row);
                }
                (cols, done)
            })
        });
        let mut ac = Autocorrelation::new(win);
        let mut row = vec![0.0f64; win];
        for t in 0..split {
            if ac.normalised(&padded32[t..t + win], &mut row) {
                for k in 0..win {
                    acc[k] += row[k];
                }
            }
        }
        if let Some(h) = later {
            let (cols, done) = h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            for (row, ok) in cols.chunks_exact(win).zip(done) {
                if ok {
                    for k in 0..win {
                        acc[k] += row[k];
                    }
                }
            }
        }
    });
    for k in 0..win {
        mean[k] = acc[k] / n as f64;
    }
    mean
}

/// The max-normalised autocorrelation of one Hann-windowed frame, through a zero-padded FFT.
struct Autocorrelation {
    win: usize,
    window: Vec<f32>,
    fwd: std::sync::Arc<dyn realfft::RealToComplex<f32>>,
    inv: std::sync::Arc<dyn realfft::ComplexToReal<f32>>,
    input: Vec<f32>,
    spec: Vec<realfft::num_complex::Complex<f32>>,
    output: Vec<f32>,
    scratch_f: Vec<realfft::num_complex::Complex<f32>>,
    scratch_i: Vec<realfft::num_complex::Complex<f32>>,
}

impl Autocorrelation {
    fn new(win: usize) -> Autocorrelation {
        // Periodic Hann window (scipy `get_window('hann', win, fftbins=True)`).
        let window: Vec<f32> =
            (0..win).map(|i| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / win as f64).cos()) as f32).collect();
        let nfft = (2 * win - 1).next_power_of_two();
        let mut planner = RealFftPlanner::<f32>::new();
        let fwd = planner.plan_fft_forward(nfft);
        let inv = planner.plan_fft_inverse(nfft);
        let (input, spec, output) = (fwd.make_input_vec(), fwd.make_output_vec(), inv.make_output_vec());
        let (scratch_f, scratch_i) = (fwd.make_scratch_vec(), inv.make_scratch_vec());
        Autocorrelation { win, window, fwd, inv, input, spec, output, scratch_f, scratch_i }
    }

    /// Writes lags `0..win` of `frame`'s autocorrelation over its largest magnitude into `out`;
    /// false (and `out` untouched) if the FFT fails.
    fn normalised(&mut self, frame: &[f32], out: &mut [f64]) -> bool {
        let win = self.win;
        for i in 0..win {
            self.input[i] = frame[i] * self.window[i];
        }
        self.input[win..].fill(0.0);
        if self.fwd.process_with_scratch(&mut self.input, &mut self.spec, &mut self.scratch_f).is_err() {
            return false;
        }
        for c in self.spec.iter_mut() {
            *c = realfft::num_complex::Complex::new(c.norm_sqr(), 0.0);
        }
        if self.inv.process_with_scratch(&mut self.spec, &mut self.output, &mut self.scratch_i).is_err() {
            return false;
        }
        // The maximum of an autocorrelation is at lag 0, but take the max like librosa does.
        // A maximum does not depend on the order it is taken in: eight lanes, so that it vectorises.
        let mut lanes = [0.0f32; 8];
        let chunks = self.output[..win].chunks_exact(8);
        let rest = chunks.remainder().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for c in chunks {
            for (l, v) in lanes.iter_mut().zip(c) {
                *l = l.max(v.abs());
            }
        }
        let peak = lanes.iter().fold(rest, |m, &l| m.max(l)) as f64;
        let norm = if peak < f32::MIN_POSITIVE as f64 { 1.0 } else { peak };
        for k in 0..win {
            out[k] = self.output[k] as f64 / norm;
        }
        true
    }
}

/// Estimates the tempo of a novelty curve sampled at `frame_rate` frames per second.
///
/// `band`, if given, restricts the answer to `[lo, hi]` BPM (a tempo hint); the prior still
/// weights the lags inside it.
pub fn estimate_tempo(
    novelty: &[f64],
    frame_rate: f64,
    settings: &TempoSettings,
    band: Option<(f64, f64)>,
) -> TempoEstimate {
    estimate_tempo_on(novelty, frame_rate, settings, band, 1)
}

/// [`estimate_tempo`] with its tempogram on `threads` threads (1 or 2; the same result).
pub fn estimate_tempo_on(
    novelty: &[f64],
    frame_rate: f64,
    settings: &TempoSettings,
    band: Option<(f64, f64)>,
    threads: usize,
) -> TempoEstimate {
    let win = window_frames(settings.window_s, frame_rate);
    let tg = tempogram_mean_on(novelty, win, threads);
    let evidence = comb_evidence(&tg, &settings.comb);
    let score = tempo_scores(&evidence, frame_rate, settings, band);
    let best = argmax(&score).unwrap_or(1).max(1);
    let mut lag = best as f64;
    if settings.refine && best > 1 && best + 1 < score.len() {
        let (a, b, c) = (score[best - 1], score[best], score[best + 1]);
        if a.is_finite() && c.is_finite() {
            let denom = a - 2.0 * b + c;
            if denom < 0.0 {
                lag += (0.5 * (a - c) / denom).clamp(-0.5, 0.5);
            }
        }
    }
    TempoEstimate { bpm: 60.0 * frame_rate / lag, tempogram_mean: tg, score }
}

/// The comb evidence per lag: the mean of `tg[k * L]` over the comb's k (0 beyond the window).
/// With the comb `[1]` this is the tempogram itself.
pub fn comb_evidence(tg: &[f64], comb: &[usize]) -> Vec<f64> {
    if comb.is_empty() || comb == [1] {
        return tg.to_vec();
    }
    (0..tg.len())
        .map(|l| comb.iter().map(|&k| tg.get(k * l).copied().unwrap_or(0.0)).sum::<f64>() / comb.len() as f64)
        .collect()
}

/// librosa's `log1p(1e6 * tg) + logprior`, with lags above `max_bpm` (and outside `band`) excluded.
pub fn tempo_scores(tg: &[f64], frame_rate: f64, settings: &TempoSettings, band: Option<(f64, f64)>) -> Vec<f64> {
    tg.iter()
        .enumerate()
        .map(|(k, &v)| {
            let bpm = lag_to_bpm(k, frame_rate);
            let excluded = k == 0 || bpm >= settings.max_bpm || band.is_some_and(|(lo, hi)| bpm < lo || bpm > hi);
            if excluded {
                f64::NEG_INFINITY
            } else {
                let z = (bpm.log2() - settings.start_bpm.log2()) / settings.std_octaves;
                (1e6 * v.max(0.0)).ln_1p() - 0.5 * z * z
            }
        })
        .collect()
}

/// First index of the maximum (numpy's `argmax` tie rule); `None` if all are -inf or NaN.
pub fn argmax(values: &[f64]) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, &v) in values.iter().enumerate() {
        if v.is_nan() || v == f64::NEG_INFINITY {
            continue;
        }
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map(|(i, _)| i)
}

/// Settings of the dynamic-programming beat tracker.
impl TempoSettings {
    /// Each setting in range; `at` names the table (`music.tempo`).
    pub fn check(&self, at: &str) -> Result<(), crate::util::toml_file::InvalidSetting> {
        use crate::util::toml_file::{InvalidSetting, in_range, in_range_above};
        in_range(&format!("{at}.start_bpm"), self.start_bpm, 30.0, 300.0)?;
        in_range_above(&format!("{at}.std_octaves"), self.std_octaves, 0.0, 4.0)?;
        in_range(&format!("{at}.window_s"), self.window_s, 1.0, 60.0)?;
        in_range(&format!("{at}.max_bpm"), self.max_bpm, 60.0, 1000.0)?;
        if self.comb.is_empty() || self.comb.len() > 8 {
            return Err(InvalidSetting(format!("{at}.comb must list 1 to 8 multiples, got {}", self.comb.len())));
        }
        for (i, &k) in self.comb.iter().enumerate() {
            in_range(&format!("{at}.comb[{i}]"), k, 1, 16)?;
        }
        Ok(())
    }
}

impl BeatSettings {
    /// Each setting in range; `at` names the table (`music.beats`).
    pub fn check(&self, at: &str) -> Result<(), crate::util::toml_file::InvalidSetting> {
        crate::util::toml_file::in_range(&format!("{at}.tightness"), self.tightness, 0.0, 10_000.0)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeatSettings {
    /// How strictly beats keep the tempo. Default 100 (librosa's `tightness`).
    pub tightness: f64,
    /// Drop weak leading and trailing beats. Default true.
    pub trim: bool,
}

impl Default for BeatSettings {
    fn default() -> Self {
        Self { tightness: 100.0, trim: true }
    }
}

/// Ellis's dynamic-programming beat tracker (librosa 0.11's `__beat_tracker`): beat frame
/// indices, ascending. Returns nothing for an all-zero novelty curve.
pub fn track_beats(novelty: &[f64], frame_rate: f64, bpm: f64, settings: &BeatSettings) -> Vec<usize> {
    let n = novelty.len();
    if n == 0 || !novelty.iter().any(|&v| v != 0.0) || !(bpm > 0.0) || !bpm.is_finite() {
        return Vec::new();
    }
    let fpb = (frame_rate * 60.0 / bpm).round().max(1.0);
    // Normalise by the standard deviation (ddof = 1).
    let mean = novelty.iter().sum::<f64>() / n as f64;
    let var = if n > 1 { novelty.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
    let norm = var.sqrt() + f64::MIN_POSITIVE;
    let onset: Vec<f64> = novelty.iter().map(|v| v / norm).collect();

    let local = local_score(&onset, fpb);
    let (backlink, cumscore) = beat_dp(&local, fpb, settings.tightness);

    // The last beat: the last local maximum of the cumulative score above half their median.
    let mut maxima = Vec::new();
    let mut is_max = vec![false; n];
    for i in 0..n {
        let prev = if i == 0 { cumscore[0] } else { cumscore[i - 1] };
        let next = if i + 1 == n { cumscore[n - 1] } else { cumscore[i + 1] };
        if cumscore[i] > prev && cumscore[i] >= next {
            is_max[i] = true;
            maxima.push(cumscore[i]);
        }
    }
    let threshold = 0.5 * crate::util::median(&maxima).unwrap_or(0.0);
    let mut tail = n - 1;
    for i in (0..n).rev() {
        if is_max[i] && cumscore[i] >= threshold {
            tail = i;
            break;
        }
    }
    let mut beats = vec![false; n];
    let mut k = tail as i64;
    while k >= 0 {
        beats[k as usize] = true;
        k = backlink[k as usize];
    }
    trim_beats(&local, &mut beats, settings.trim);
    beats.iter().enumerate().filter(|(_, b)| **b).map(|(i, _)| i).collect()
}

/// Gaussian-smoothed onset envelope (librosa's `__beat_local_score`, static tempo), including
/// its slightly truncated kernel at the start.
fn local_score(onset: &[f64], fpb: f64) -> Vec<f64> {
    let n = onset.len() as i64;
    let half = fpb as i64;
    let window: Vec<f64> = (-half..=half).map(|k| (-0.5 * (k as f64 * 32.0 / fpb).powi(2)).exp()).collect();
    let kk = window.len() as i64;
    let mut out = vec![0.0; onset.len()];
    for i in 0..n {
        let lo = 0.max(i + kk / 2 - n + 1);
        let hi = (i + kk / 2).min(kk);
        let mut s = 0.0;
        for k in lo..hi {
            s += window[k as usize] * onset[(i + kk / 2 - k) as usize];
        }
        out[i as usize] = s;
    }
    out
}

/// The core dynamic programme: best predecessor of every frame and the cumulative score.
fn beat_dp(local: &[f64], fpb: f64, tightness: f64) -> (Vec<i64>, Vec<f64>) {
    let n = local.len();
    let score_thresh = 0.01 * local.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut backlink = vec![-1i64; n];
    let mut cumscore = vec![0.0f64; n];
    let mut first_beat = true;
    let ln_fpb = fpb.ln();
    // numpy rounds half to even.
    let start_off = round_half_even(fpb / 2.0) as i64;
    let end_off = (2.0 * fpb) as i64;
    // Penalties depend only on the gap, so tabulate them.
    let penalty: Vec<f64> = (0..=end_off)
        .map(|gap| if gap == 0 { 0.0 } else { tightness * ((gap as f64).ln() - ln_fpb).powi(2) })
        .collect();
    for i in 0..n {
        let mut best = f64::NEG_INFINITY;
        let mut loc_best = -1i64;
        let hi = i as i64 - start_off;
        let lo = i as i64 - end_off;
        let mut loc = hi;
        while loc >= lo {
            if loc < 0 {
                break;
            }
            let gap = (i as i64 - loc) as usize;
            let s = cumscore[loc as usize] - penalty[gap];
            if s > best {
                best = s;
                loc_best = loc;
            }
            loc -= 1;
        }
        cumscore[i] = if loc_best >= 0 { local[i] + best } else { local[i] };
        if first_beat && local[i] < score_thresh {
            backlink[i] = -1;
        } else {
            backlink[i] = loc_best;
            first_beat = false;
        }
    }
    (backlink, cumscore)
}

fn round_half_even(x: f64) -> f64 {
    let r = x.round();
    if (x - x.trunc()).abs() == 0.5 { 2.0 * (x / 2.0).round() } else { r }
}

/// librosa 0.11's `__trim_beats`: frames at the start and end whose local score is at most half
/// the RMS of the (Hann-smoothed) local score at beats lose their beat.
fn trim_beats(local: &[f64], beats: &mut [bool], trim: bool) {
    let at_beats: Vec<f64> = local.iter().zip(beats.iter()).filter(|(_, b)| **b).map(|(v, _)| *v).collect();
    // np.convolve(x, hanning(5)) sliced [2 : len(local) + 2]: the full convolution minus 2.
    let w = [0.0, 0.5, 1.0, 0.5, 0.0];
    let full_len = at_beats.len() + w.len() - 1;
    let mut smooth = Vec::with_capacity(full_len);
    for i in 0..full_len {
        let mut s = 0.0;
        for (k, wk) in w.iter().enumerate() {
            if i >= k && i - k < at_beats.len() {
                s += wk * at_beats[i - k];
            }
        }
        smooth.push(s);
    }
    let start = 2.min(smooth.len());
    let end = (local.len() + 2).min(smooth.len());
    let smooth = &smooth[start..end];
    let threshold = if trim && !smooth.is_empty() {
        0.5 * (smooth.iter().map(|v| v * v).sum::<f64>() / smooth.len() as f64).sqrt()
    } else {
        0.0
    };
    let n = local.len();
    let mut i = 0;
    while i < n && local[i] <= threshold {
        beats[i] = false;
        i += 1;
    }
    let mut j = n as i64 - 1;
    while j >= 0 && local[j as usize] <= threshold {
        beats[j as usize] = false;
        j -= 1;
    }
}

/// Beat F-measure (mir_eval's definition): a detected beat is a hit if it lies within `window_s`
/// of a reference beat not yet matched. Beats in the first 5 s are ignored by mir_eval's
/// `trim_beats`; pass `skip_s = 5.0` for the same.
pub fn beat_f_measure(reference_s: &[f64], estimated_s: &[f64], window_s: f64, skip_s: f64) -> f64 {
    let r: Vec<f64> = reference_s.iter().cloned().filter(|&t| t >= skip_s).collect();
    let e: Vec<f64> = estimated_s.iter().cloned().filter(|&t| t >= skip_s).collect();
    if r.is_empty() || e.is_empty() {
        return 0.0;
    }
    // Greedy one-to-one matching in time order is optimal for a window smaller than half the
    // beat period; mir_eval uses a bipartite matching, which coincides here.
    let mut used = vec![false; e.len()];
    let mut hits = 0usize;
    for &t in &r {
        let mut best: Option<(usize, f64)> = None;
        for (k, &u) in e.iter().enumerate() {
            if used[k] {
                continue;
            }
            let d = (u - t).abs();
            if d <= window_s && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((k, d));
            }
        }
        if let Some((k, _)) = best {
            used[k] = true;
            hits += 1;
        }
    }
    let p = hits as f64 / e.len() as f64;
    let rc = hits as f64 / r.len() as f64;
    if p + rc == 0.0 { 0.0 } else { 2.0 * p * rc / (p + rc) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A click train: impulses every `period` frames plus a little ripple.
    fn clicks(n: usize, period: f64, phase: f64) -> Vec<f64> {
        let mut v = vec![0.0; n];
        let mut t = phase;
        while (t as usize) < n {
            v[t as usize] = 1.0;
            t += period;
        }
        v
    }

    /// Two threads give the one-thread tempogram bit for bit (the frames are added in order), on
    /// a curve whose values all differ, so that any change of order shows in the sums.
    #[test]
    fn the_tempogram_on_two_threads_is_the_one_thread_tempogram_bit_for_bit() {
        let fr = 22050.0 / 512.0;
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut ripple = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let nov: Vec<f64> = clicks(5001, fr * 60.0 / 131.0, 7.0).into_iter().map(|v| v + 0.3 * ripple()).collect();
        let win = window_frames(8.0, fr);
        let one = tempogram_mean_on(&nov, win, 1);
        let two = tempogram_mean_on(&nov, win, 2);
        assert_eq!(
            one.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            two.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let settings = TempoSettings::default();
        assert_eq!(estimate_tempo_on(&nov, fr, &settings, None, 2), estimate_tempo(&nov, fr, &settings, None));
        // Short curves stay on one thread, and give the same again.
        assert_eq!(tempogram_mean_on(&nov[..300], win, 2), tempogram_mean_on(&nov[..300], win, 1));
    }

    #[test]
    fn click_train_tempo_and_beats() {
        let fr = 22050.0 / 512.0;
        // 120 BPM = 21.53 frames per beat.
        let period = fr * 60.0 / 120.0;
        let nov = clicks(2000, period, 10.0);
        let est = estimate_tempo(&nov, fr, &TempoSettings::default(), None);
        assert!((est.bpm - 120.0).abs() / 120.0 < 0.03, "{}", est.bpm);
        let beats = track_beats(&nov, fr, est.bpm, &BeatSettings::default());
        assert!(beats.len() > 80, "{}", beats.len());
        // Every detected beat within 2 frames of a click.
        for b in &beats {
            let k = ((*b as f64 - 10.0) / period).round();
            let click = 10.0 + k * period;
            assert!((*b as f64 - click).abs() <= 2.0, "beat {b} vs {click}");
        }
    }

    #[test]
    fn band_restricts_the_answer() {
        let fr = 60.0;
        // 70 BPM clicks: the unrestricted estimate finds 70, the band keeps the answer inside.
        let nov = clicks(3000, 60.0 * 60.0 / 70.0, 5.0);
        let free = estimate_tempo(&nov, fr, &TempoSettings::default(), None);
        assert!((free.bpm - 70.0).abs() < 2.0, "{}", free.bpm);
        let est = estimate_tempo(&nov, fr, &TempoSettings::default(), Some((100.0, 220.0)));
        assert!(est.bpm >= 100.0 && est.bpm <= 220.0, "{}", est.bpm);
        // 140 BPM clicks inside the band are found.
        let nov = clicks(3000, 60.0 * 60.0 / 140.0, 5.0);
        let est = estimate_tempo(&nov, fr, &TempoSettings::default(), Some((100.0, 220.0)));
        assert!((est.bpm - 140.0).abs() < 4.0, "{}", est.bpm);
    }

    #[test]
    fn comb_prefers_the_period_that_repeats_at_its_multiples() {
        // Accents every 4 "beats" with three steps per 4 beats (salsa's 1, 2, 3, pause): the
        // steps fall every 4/3 beat on average; the comb [1, 2, 4, 8] finds the beat.
        let fr = 100.0;
        let beat = 100.0 * 60.0 / 170.0; // 170 BPM
        let mut nov = vec![0.0; 6000];
        let mut k = 0usize;
        loop {
            let t = 20.0 + k as f64 * beat;
            if t as usize >= nov.len() {
                break;
            }
            if k % 4 != 3 {
                // A burst of foot motion around each step.
                for (i, v) in nov.iter_mut().enumerate() {
                    *v += (if k % 4 == 0 { 1.5 } else { 1.0 }) * (-0.5 * ((i as f64 - t) / 4.0).powi(2)).exp();
                }
            }
            k += 1;
        }
        let s =
            TempoSettings { comb: vec![1, 2, 4, 8], start_bpm: (100.0f64 * 220.0).sqrt(), ..TempoSettings::default() };
        let est = estimate_tempo(&nov, fr, &s, Some((100.0, 220.0)));
        assert!((est.bpm - 170.0).abs() / 170.0 < 0.03, "{}", est.bpm);
    }

    #[test]
    fn silence_gives_no_beats() {
        assert!(track_beats(&vec![0.0; 500], 43.0, 120.0, &BeatSettings::default()).is_empty());
    }

    #[test]
    fn f_measure_basics() {
        let r: Vec<f64> = (0..100).map(|i| 5.0 + i as f64 * 0.5).collect();
        assert!((beat_f_measure(&r, &r, 0.07, 5.0) - 1.0).abs() < 1e-12);
        let shifted: Vec<f64> = r.iter().map(|t| t + 0.1).collect();
        assert_eq!(beat_f_measure(&r, &shifted, 0.07, 5.0), 0.0);
        let half: Vec<f64> = r.iter().step_by(2).cloned().collect();
        let f = beat_f_measure(&r, &half, 0.07, 5.0);
        assert!((f - 2.0 / 3.0).abs() < 0.02, "{f}");
    }

    #[test]
    fn round_half_even_matches_numpy() {
        assert_eq!(round_half_even(10.5), 10.0);
        assert_eq!(round_half_even(11.5), 12.0);
        assert_eq!(round_half_even(11.0), 11.0);
        assert_eq!(round_half_even(11.4), 11.0);
    }
}
