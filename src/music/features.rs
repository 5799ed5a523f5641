//! Frame-level music features on librosa's grid: hop 512 samples, centred frames.
//!
//! - onset strength: log-power mel spectrogram (n_fft 2048, 128 Slaney mels, `power_to_db` with
//!   top_db 80), first difference over time, half-wave rectified, mean over bands, shifted by
//!   `1 + n_fft / (2 hop)` frames (librosa's `onset_strength`);
//! - frame RMS (frame 2048, hop 512, zero-padded centred frames: librosa's `feature.rms`);
//! - a low-frequency energy curve (mel bands below 200 Hz) for choosing the downbeat phase.

use realfft::RealFftPlanner;

pub const N_FFT: usize = 2048;
pub const HOP: usize = 512;
pub const N_MELS: usize = 128;
/// Mel bands whose centre lies below this count as "low frequency" for downbeats.
pub const LOW_FREQ_HZ: f64 = 200.0;

/// Number of centred frames for `n` samples.
pub fn frame_count(n: usize) -> usize {
    1 + n / HOP
}

/// Time of frame `i` in seconds (librosa's `frames_to_time`).
pub fn frame_time_s(i: usize, rate_hz: u32) -> f64 {
    (i * HOP) as f64 / rate_hz as f64
}

fn hz_to_mel(f: f64) -> f64 {
    let f_sp = 200.0 / 3.0;
    let min_log_hz = 1000.0;
    let min_log_mel = min_log_hz / f_sp;
    let logstep = 6.4f64.ln() / 27.0;
    if f >= min_log_hz { min_log_mel + (f / min_log_hz).ln() / logstep } else { f / f_sp }
}

fn mel_to_hz(m: f64) -> f64 {
    let f_sp = 200.0 / 3.0;
    let min_log_hz = 1000.0;
    let min_log_mel = min_log_hz / f_sp;
    let logstep = 6.4f64.ln() / 27.0;
    if m >= min_log_mel { min_log_hz * (logstep * (m - min_log_mel)).exp() } else { f_sp * m }
}

/// A sparse mel filter: the first FFT bin it covers and its weights.
pub struct MelFilter {
    pub start_bin: usize,
    pub weights: Vec<f32>,
    pub centre_hz: f64,
}

/// librosa's `filters.mel(sr, n_fft, n_mels, fmin=0, fmax=sr/2, htk=False, norm='slaney')`.
pub fn mel_filterbank(rate_hz: u32, n_fft: usize, n_mels: usize) -> Vec<MelFilter> {
    let sr = rate_hz as f64;
    let n_bins = n_fft / 2 + 1;
    let fftfreqs: Vec<f64> = (0..n_bins).map(|k| k as f64 * sr / n_fft as f64).collect();
    let min_mel = hz_to_mel(0.0);
    let max_mel = hz_to_mel(sr / 2.0);
    let mel_f: Vec<f64> =
        (0..n_mels + 2).map(|i| mel_to_hz(min_mel + (max_mel - min_mel) * i as f64 / (n_mels + 1) as f64)).collect();
    (0..n_mels)
        .map(|i| {
            let fdiff_lo = mel_f[i + 1] - mel_f[i];
            let fdiff_hi = mel_f[i + 2] - mel_f[i + 1];
            let enorm = 2.0 / (mel_f[i + 2] - mel_f[i]);
            let w: Vec<f64> = fftfreqs
                .iter()
                .map(|&f| {
                    let lower = -(mel_f[i] - f) / fdiff_lo;
                    let upper = (mel_f[i + 2] - f) / fdiff_hi;
                    lower.min(upper).max(0.0) * enorm
                })
                .collect();
            let start = w.iter().position(|&v| v > 0.0).unwrap_or(0);
            let end = w.iter().rposition(|&v| v > 0.0).map(|e| e + 1).unwrap_or(start);
            MelFilter {
                start_bin: start,
                weights: w[start..end].iter().map(|&v| v as f32).collect(),
                centre_hz: mel_f[i + 1],
            }
        })
        .collect()
}

/// Frame-level features of one track.
#[derive(Clone, Debug)]
pub struct FrameFeatures {
    /// Onset strength per frame (librosa's `onset_strength`).
    pub onset: Vec<f32>,
    /// RMS per frame (librosa's `feature.rms`).
    pub rms: Vec<f32>,
    /// Low-frequency energy per frame: mean dB over mel bands below [`LOW_FREQ_HZ`].
    pub low_db: Vec<f32>,
    /// The waveform's minimum and maximum over each block of [`HOP`] samples (the last block
    /// may be shorter), for plots.
    pub waveform_min: Vec<f32>,
    pub waveform_max: Vec<f32>,
}

/// Computes onset strength, low-frequency energy and RMS for mono audio.
pub fn frame_features(y: &[f32], rate_hz: u32) -> FrameFeatures {
    let mut s = FrameStream::new(rate_hz);
    s.push(y);
    s.finish(y)
}

/// [`frame_features`] over audio that arrives as a growing prefix (the samples of a track
/// still being decoded): each frame's mel powers, each hop's sum of squares (for RMS) and each
/// hop's waveform envelope are computed as soon as their samples are there, and what needs the
/// whole track's loudest band (the dB floor, then the flux) once the whole track is. Every
/// value goes through the same operations as in one pass, so the features are bit-identical.
pub struct FrameStream {
    mels: Vec<MelFilter>,
    low_bands: Vec<usize>,
    window: Vec<f32>,
    fft: std::sync::Arc<dyn realfft::RealToComplex<f32>>,
    input: Vec<f32>,
    spec: Vec<realfft::num_complex::Complex<f32>>,
    scratch: Vec<realfft::num_complex::Complex<f32>>,
    power: Vec<f32>,
    /// Mel power in dB, frame-major, for the frames done.
    mel_db: Vec<f32>,
    global_max: f32,
    /// Frames done.
    next: usize,
    /// Sums of squares of the hop-sized blocks of the zero-padded signal done so far
    /// ([`frame_rms`]'s blocks).
    block_sums: Vec<f64>,
    /// Envelope blocks done (whole blocks of [`HOP`] samples).
    env_min: Vec<f32>,
    env_max: Vec<f32>,
}

impl FrameStream {
    pub fn new(rate_hz: u32) -> FrameStream {
        let mels = mel_filterbank(rate_hz, N_FFT, N_MELS);
        let low_bands: Vec<usize> = (0..N_MELS).filter(|&m| mels[m].centre_hz < LOW_FREQ_HZ).collect();
        let window: Vec<f32> = (0..N_FFT)
            .map(|i| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / N_FFT as f64).cos()) as f32)
            .collect();
        let mut planner = RealFftPlanner::<f32>::new();
        let fft = planner.plan_fft_forward(N_FFT);
        let (input, spec, scratch) = (fft.make_input_vec(), fft.make_output_vec(), fft.make_scratch_vec());
        FrameStream {
            mels,
            low_bands,
            window,
            fft,
            input,
            spec,
            scratch,
            power: vec![0.0f32; N_FFT / 2 + 1],
            mel_db: Vec::new(),
            global_max: f32::NEG_INFINITY,
            next: 0,
            block_sums: Vec::new(),
            env_min: Vec::new(),
            env_max: Vec::new(),
        }
    }

    /// Computes every frame whose window lies inside `y` (the samples so far).
    pub fn push(&mut self, y: &[f32]) {
        let pad = N_FFT / 2;
        // Frame t covers samples [t*HOP - pad, t*HOP - pad + N_FFT).
        while self.next * HOP + N_FFT - pad <= y.len() {
            self.frame(y, self.next);
            self.next += 1;
        }
        // RMS blocks (block b covers y[b*HOP - pad ..][..HOP]) and envelope blocks that are whole.
        while (self.block_sums.len() * HOP + HOP) as i64 - pad as i64 <= y.len() as i64 {
            self.block_sums.push(block_sum_sq(y, self.block_sums.len(), HOP, pad));
        }
        while (self.env_min.len() + 1) * HOP <= y.len() {
            let (lo, hi) = min_max(&y[self.env_min.len() * HOP..(self.env_min.len() + 1) * HOP]);
            self.env_min.push(lo);
            self.env_max.push(hi);
        }
    }

    /// One frame, zero-padded where its window leaves `y`.
    fn frame(&mut self, y: &[f32], t: usize) {
        let pad = N_FFT / 2;
        let start = (t * HOP) as i64 - pad as i64;
        if start >= 0 && start as usize + N_FFT <= y.len() {
            let frame = &y[start as usize..start as usize + N_FFT];
            for i in 0..N_FFT {
                self.input[i] = frame[i] * self.window[i];
            }
        } else {
            for i in 0..N_FFT {
                let k = start + i as i64;
                let v = if k >= 0 && (k as usize) < y.len() { y[k as usize] } else { 0.0 };
                self.input[i] = v * self.window[i];
            }
        }
        let row_start = self.mel_db.len();
        self.mel_db.resize(row_start + N_MELS, 0.0);
        if self.fft.process_with_scratch(&mut self.input, &mut self.spec, &mut self.scratch).is_err() {
            return;
        }
        for (p, c) in self.power.iter_mut().zip(&self.spec) {
            *p = c.norm_sqr();
        }
        let row = &mut self.mel_db[row_start..row_start + N_MELS];
        for (m, filt) in self.mels.iter().enumerate() {
            let bins = &self.power[filt.start_bin..filt.start_bin + filt.weights.len()];
            let e: f32 = bins.iter().zip(&filt.weights).map(|(a, b)| a * b).sum();
            let db = 10.0 * e.max(1e-10).log10();
            row[m] = db;
            self.global_max = self.global_max.max(db);
        }
    }

    /// The features of the whole track `y` (the prefixes pushed before were prefixes of it).
    pub fn finish(mut self, y: &[f32]) -> FrameFeatures {
        let n_frames = frame_count(y.len());
        while self.next < n_frames {
            self.frame(y, self.next);
            self.next += 1;
        }
        let pad = N_FFT / 2;
        let per = N_FFT / HOP;
        while self.block_sums.len() < n_frames + per {
            self.block_sums.push(block_sum_sq(y, self.block_sums.len(), HOP, pad));
        }
        let rms = rms_from_block_sums(&self.block_sums, n_frames, N_FFT, HOP);
        let (mut waveform_min, mut waveform_max) = (self.env_min, self.env_max);
        for c in y[waveform_min.len() * HOP..].chunks(HOP) {
            let (lo, hi) = min_max(c);
            waveform_min.push(lo);
            waveform_max.push(hi);
        }
        let (mel_db, low_bands) = (self.mel_db, self.low_bands);
        // The dB floor, 80 dB under the track's loudest band (librosa's top_db), applied as read.
        let floor = self.global_max - 80.0;
        let clip = |v: f32| if v < floor { floor } else { v };
        // Spectral flux, mean over bands, shifted right by lag + n_fft / (2 hop) = 3 frames.
        let shift = 1 + N_FFT / (2 * HOP);
        let mut onset = vec![0.0f32; n_frames];
        for t in shift..n_frames {
            let u = t - shift; // flux between frames u and u + 1
            if u + 1 >= n_frames {
                break;
            }
            let a = &mel_db[u * N_MELS..(u + 1) * N_MELS];
            let b = &mel_db[(u + 1) * N_MELS..(u + 2) * N_MELS];
            let s: f32 = a.iter().zip(b).map(|(&x, &y)| (clip(y) - clip(x)).max(0.0)).sum();
            onset[t] = s / N_MELS as f32;
        }
        let low_db: Vec<f32> = (0..n_frames)
            .map(|t| {
                if low_bands.is_empty() {
                    0.0
                } else {
                    low_bands.iter().map(|&m| clip(mel_db[t * N_MELS + m])).sum::<f32>() / low_bands.len() as f32
                }
            })
            .collect();
        FrameFeatures { onset, rms, low_db, waveform_min, waveform_max }
    }
}

/// The smallest and largest sample of a block.
fn min_max(c: &[f32]) -> (f32, f32) {
    c.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)))
}

/// The sum of squares of block `b` of `y` zero-padded by `pad` at the start: samples
/// `[b*hop - pad, b*hop - pad + hop)`, in f64, in sample order.
fn block_sum_sq(y: &[f32], b: usize, hop: usize, pad: usize) -> f64 {
    let start = (b * hop) as i64 - pad as i64;
    if start >= 0 && start as usize + hop <= y.len() {
        y[start as usize..start as usize + hop].iter().map(|&v| (v as f64) * (v as f64)).sum()
    } else {
        (start..start + hop as i64).map(|k| sq_at(y, k)).sum()
    }
}

/// The square of sample `k` of `y` in f64, 0 outside it (the zero padding).
fn sq_at(y: &[f32], k: i64) -> f64 {
    if k >= 0 && (k as usize) < y.len() {
        let v = y[k as usize] as f64;
        v * v
    } else {
        0.0
    }
}

/// Frame RMS from consecutive block sums: frame t is blocks `t .. t + frame_length / hop`.
fn rms_from_block_sums(block_sums: &[f64], n_frames: usize, frame_length: usize, hop: usize) -> Vec<f32> {
    let per = frame_length / hop;
    (0..n_frames)
        .map(|t| ((block_sums[t..t + per].iter().sum::<f64>() / frame_length as f64).max(0.0)).sqrt() as f32)
        .collect()
}

/// RMS of centred, zero-padded frames (librosa's `feature.rms(center=True, pad_mode='constant')`).
///
/// When the frame length is a multiple of the hop, each frame's sum of squares is the sum of
/// whole hop-sized blocks (exact, no running subtraction); otherwise frames are summed directly.
pub fn frame_rms(y: &[f32], frame_length: usize, hop: usize) -> Vec<f32> {
    let n_frames = 1 + y.len() / hop;
    let pad = frame_length / 2;
    if frame_length % hop == 0 && pad % hop == 0 {
        // Block b covers padded samples [b*hop, (b+1)*hop), i.e. y[b*hop - pad ..].
        let block_sums: Vec<f64> = (0..n_frames + frame_length / hop).map(|b| block_sum_sq(y, b, hop, pad)).collect();
        rms_from_block_sums(&block_sums, n_frames, frame_length, hop)
    } else {
        (0..n_frames)
            .map(|t| {
                let start = (t * hop) as i64 - pad as i64;
                let s: f64 = (start..start + frame_length as i64).map(|k| sq_at(y, k)).sum();
                ((s / frame_length as f64).max(0.0)).sqrt() as f32
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mel_scale_round_trips() {
        for f in [0.0, 100.0, 999.0, 1000.0, 4000.0, 11025.0] {
            assert!((mel_to_hz(hz_to_mel(f)) - f).abs() < 1e-6);
        }
    }

    #[test]
    fn slaney_filters_have_unit_area_in_hz() {
        // Slaney normalisation makes each triangle's area (in Hz) equal to 1.
        let mels = mel_filterbank(22050, 2048, 128);
        let df = 22050.0 / 2048.0;
        for m in mels.iter().skip(10) {
            let area: f64 = m.weights.iter().map(|&w| w as f64 * df).sum();
            assert!((area - 1.0).abs() < 0.05, "{area}");
        }
    }

    #[test]
    fn rms_of_a_constant() {
        let y = vec![0.5f32; 22050];
        let r = frame_rms(&y, 2048, 512);
        assert_eq!(r.len(), 1 + 22050 / 512);
        assert!((r[10] - 0.5).abs() < 1e-6);
        // The first frame is half padding.
        assert!((r[0] - 0.5 * 0.5f32.sqrt()).abs() < 1e-3, "{}", r[0]);
    }

    #[test]
    fn onset_peaks_at_a_click() {
        let mut y = vec![0.0f32; 22050 * 2];
        for v in &mut y[22050..22050 + 200] {
            *v = 0.8;
        }
        let f = frame_features(&y, 22050);
        let peak = f.onset.iter().enumerate().fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b }).0;
        let t = frame_time_s(peak, 22050);
        assert!((t - 1.0).abs() < 0.06, "{t}");
    }
}
