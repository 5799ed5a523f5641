//! Music analysis: decode, onset strength, tempo, beats, bars of 4 beats with a downbeat phase,
//! and the mean RMS of every bar (the paper's music feature). METHOD.md section 2.
//!
//! 1. [`decode::load_mono`]: symphonia decode, channel mean, resample to 22050 Hz (rubato).
//! 2. [`features::frame_features`]: onset strength, frame RMS, low-frequency energy.
//! 3. [`crate::rhythm::estimate_tempo`] and [`crate::rhythm::track_beats`]: the shared tracker.
//! 4. [`make_bars`]: groups of 4 beats from the chosen downbeat phase, each with its RMS mean.

pub mod decode;
pub mod features;
pub mod grid;
pub mod midi;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::rhythm::{self, BeatSettings, TempoSettings};

/// How the first beat of each bar is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DownbeatRule {
    /// The phase (0..3) whose beats carry the most onset and low-frequency energy.
    Energy,
    /// The first tracked beat starts the first bar.
    FirstBeat,
}

/// Settings of the music analysis (`[music]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MusicSettings {
    /// Tempo estimation (librosa's defaults).
    pub tempo: TempoSettings,
    /// Beat tracking (librosa's defaults).
    pub beats: BeatSettings,
    /// Beats per bar. Default 4.
    pub beats_per_bar: usize,
    /// Downbeat phase rule: `"energy"` (default) or `"first_beat"`.
    pub downbeat: DownbeatRule,
}

impl Default for MusicSettings {
    fn default() -> Self {
        Self {
            tempo: TempoSettings::default(),
            beats: BeatSettings::default(),
            beats_per_bar: 4,
            downbeat: DownbeatRule::Energy,
        }
    }
}

/// One bar of music (a "part" q of the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bar {
    pub start_s: f64,
    pub end_s: f64,
    /// The bar's beat times, first to last, including the next bar's first beat (5 for 4/4).
    pub beats_s: Vec<f64>,
    /// Mean frame RMS over frames whose time lies in `[start_s, end_s)`.
    pub rms_mean: f64,
}

/// The analysis of one track.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MusicAnalysis {
    pub path: String,
    pub content_hash: String,
    pub duration_s: f64,
    pub source_rate_hz: u32,
    pub source_channels: usize,
    pub truncated: bool,
    /// The tempo of the tracked beats: `60 (n - 1) / (last - first)` over n beats (at least 8),
    /// free of the lag grid's quantisation (about 2.5% at 140 BPM).
    pub tempo_bpm: f64,
    /// The tempo the beat tracker was given: librosa's integer-lag estimate.
    pub tempo_lag_bpm: f64,
    pub beats_s: Vec<f64>,
    /// Index of the first beat of the first bar.
    pub downbeat_phase: usize,
    pub bars: Vec<Bar>,
    /// Frames per second of the feature curves below.
    pub frame_rate_hz: f64,
    pub onset: Vec<f32>,
    pub rms: Vec<f32>,
    /// A decimated waveform envelope for plots: (min, max) per feature frame.
    pub waveform_min: Vec<f32>,
    pub waveform_max: Vec<f32>,
}

/// Why a track could not be analysed.
#[derive(Debug, thiserror::Error)]
pub enum MusicError {
    #[error(transparent)]
    Decode(#[from] decode::DecodeError),
    #[error("{}: {message}", path.display())]
    Analysis { path: PathBuf, message: String },
}

/// Analyses a file (no cache).
pub fn analyze_file(path: &Path, settings: &MusicSettings) -> Result<MusicAnalysis, MusicError> {
    // The content hash is computed while the decoder starts on the other thread.
    let mut hash: Result<String, std::io::Error> = Ok(String::new());
    let mut a = analyze_overlapped(
        path,
        &mut || hash = std::fs::read(path).map(|b| crate::util::content_hash(&b)),
        String::new(),
        settings,
    )?;
    a.content_hash = hash.map_err(|source| decode::DecodeError::Io { path: path.to_owned(), source })?;
    Ok(a)
}

/// Decodes on a second thread while this one resamples and computes the frame features of
/// what has arrived ([`decode::load_mono_overlapped`], [`features::FrameStream`]): the analysis
/// costs little more than the decoding. The result is [`analyze_samples`]'s on
/// [`decode::load_mono`], bit for bit.
fn analyze_overlapped(
    path: &Path,
    first: &mut dyn FnMut(),
    content_hash: String,
    settings: &MusicSettings,
) -> Result<MusicAnalysis, MusicError> {
    let t0 = std::time::Instant::now();
    let mut frames = features::FrameStream::new(decode::ANALYSIS_RATE_HZ);
    let audio = decode::load_mono_overlapped(path, first, &mut |so_far| frames.push(so_far))?;
    if audio.samples.is_empty() {
        return Err(MusicError::Analysis { path: path.to_owned(), message: "no samples".into() });
    }
    let t1 = std::time::Instant::now();
    let f = frames.finish(&audio.samples);
    tracing::debug!(
        "{}: decoded and resampled {:.1} ms, frames finished {:.1} ms",
        path.display(),
        (t1 - t0).as_secs_f64() * 1e3,
        t1.elapsed().as_secs_f64() * 1e3
    );
    analyze_frames(&audio, f, path, content_hash, settings)
}

/// Analyses decoded mono audio at the analysis rate.
pub fn analyze_samples(
    audio: &decode::MonoAudio,
    path: &Path,
    content_hash: String,
    settings: &MusicSettings,
) -> Result<MusicAnalysis, MusicError> {
    let rate = audio.sample_rate_hz;
    let y = &audio.samples;
    if y.is_empty() {
        return Err(MusicError::Analysis { path: path.to_owned(), message: "no samples".into() });
    }
    let frames = features::frame_features(y, rate);
    analyze_frames(audio, frames, path, content_hash, settings)
}

/// The analysis after the frame features: tempo, beats, downbeat, bars.
fn analyze_frames(
    audio: &decode::MonoAudio,
    frames: features::FrameFeatures,
    path: &Path,
    content_hash: String,
    settings: &MusicSettings,
) -> Result<MusicAnalysis, MusicError> {
    let rate = audio.sample_rate_hz;
    let y = &audio.samples;
    let t1 = std::time::Instant::now();
    let frame_rate = rate as f64 / features::HOP as f64;
    let onset: Vec<f64> = frames.onset.iter().map(|&v| v as f64).collect();
    let (tempo_lag_bpm, beat_frames) = if onset.iter().any(|&v| v > 0.0) {
        // Two threads: by now the decoding thread has finished, and its core is free.
        let est = rhythm::estimate_tempo_on(&onset, frame_rate, &settings.tempo, None, 2);
        tracing::debug!("{}: tempo {:.1} ms", path.display(), t1.elapsed().as_secs_f64() * 1e3);
        let beats = rhythm::track_beats(&onset, frame_rate, est.bpm, &settings.beats);
        (est.bpm, beats)
    } else {
        (0.0, Vec::new())
    };
    tracing::debug!("{}: tempo and beats {:.1} ms", path.display(), t1.elapsed().as_secs_f64() * 1e3);
    let beats_s: Vec<f64> = beat_frames.iter().map(|&b| features::frame_time_s(b, rate)).collect();
    let tempo_bpm = beat_grid_tempo(&beats_s).unwrap_or(tempo_lag_bpm);
    let per_bar = settings.beats_per_bar.max(1);
    let downbeat_phase = match settings.downbeat {
        DownbeatRule::FirstBeat => 0,
        DownbeatRule::Energy => downbeat_phase(&beat_frames, &frames.onset, &frames.low_db, per_bar),
    };
    let bars = make_bars(&beats_s, downbeat_phase, per_bar, &frames.rms, rate);
    tracing::debug!(
        "{}: bars and envelope done {:.1} ms after the frames",
        path.display(),
        t1.elapsed().as_secs_f64() * 1e3
    );
    Ok(MusicAnalysis {
        path: path.display().to_string(),
        content_hash,
        duration_s: y.len() as f64 / rate as f64,
        source_rate_hz: audio.source_rate_hz,
        source_channels: audio.source_channels,
        truncated: audio.truncated,
        tempo_bpm,
        tempo_lag_bpm,
        beats_s,
        downbeat_phase,
        bars,
        frame_rate_hz: frame_rate,
        onset: frames.onset,
        rms: frames.rms,
        waveform_min: frames.waveform_min,
        waveform_max: frames.waveform_max,
    })
}

/// The mean rate of a beat sequence, BPM, when it has at least 8 beats.
pub fn beat_grid_tempo(beats_s: &[f64]) -> Option<f64> {
    let n = beats_s.len();
    if n < 8 {
        return None;
    }
    let span = beats_s[n - 1] - beats_s[0];
    (span > 0.0).then(|| 60.0 * (n - 1) as f64 / span)
}

/// The downbeat phase (0..per_bar) whose beats carry the most energy: the sum of the onset
/// strength and the low-frequency level at those beats, each z-scored over all beats.
pub fn downbeat_phase(beat_frames: &[usize], onset: &[f32], low_db: &[f32], per_bar: usize) -> usize {
    if beat_frames.len() < 2 * per_bar {
        return 0;
    }
    let pick = |curve: &[f32]| -> Vec<f64> {
        // Max over a +-2 frame neighbourhood: beats sit within a frame or two of the onset peak.
        beat_frames
            .iter()
            .map(|&b| {
                let lo = b.saturating_sub(2);
                let hi = (b + 3).min(curve.len());
                curve[lo..hi].iter().cloned().fold(f32::MIN, f32::max) as f64
            })
            .collect()
    };
    let z = |v: Vec<f64>| -> Vec<f64> {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let s = crate::util::std_dev(&v).max(1e-9);
        v.into_iter().map(|x| (x - m) / s).collect()
    };
    let a = z(pick(onset));
    let b = z(pick(low_db));
    let mut best = (0usize, f64::NEG_INFINITY);
    for phase in 0..per_bar {
        let idx: Vec<usize> = (phase..beat_frames.len()).step_by(per_bar).collect();
        let score = idx.iter().map(|&i| a[i] + b[i]).sum::<f64>() / idx.len() as f64;
        if score > best.1 + 1e-12 {
            best = (phase, score);
        }
    }
    best.0
}

/// Bars of `per_bar` beats starting at beat `phase`; bar k spans beats `phase + k*per_bar` to
/// `phase + (k+1)*per_bar` inclusive. RMS mean over frames with time in `[start, end)`.
pub fn make_bars(beats_s: &[f64], phase: usize, per_bar: usize, rms: &[f32], rate_hz: u32) -> Vec<Bar> {
    let mut bars = Vec::new();
    let mut k = phase;
    while k + per_bar < beats_s.len() {
        let start_s = beats_s[k];
        let end_s = beats_s[k + per_bar];
        bars.push(Bar {
            start_s,
            end_s,
            beats_s: beats_s[k..=k + per_bar].to_vec(),
            rms_mean: bar_rms_mean(rms, rate_hz, start_s, end_s),
        });
        k += per_bar;
    }
    bars
}

/// Mean RMS over frames whose time lies in `[start_s, end_s)`, summed in frame order.
pub fn bar_rms_mean(rms: &[f32], rate_hz: u32, start_s: f64, end_s: f64) -> f64 {
    // Frame times rise with the index: the frames at or after a time are a suffix, found by
    // bisection on the same comparison a scan would make.
    let first_at = |s: f64| {
        let (mut lo, mut hi) = (0usize, rms.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if features::frame_time_s(mid, rate_hz) >= s { hi = mid } else { lo = mid + 1 }
        }
        lo
    };
    let (a, b) = (first_at(start_s), first_at(end_s));
    if a >= b {
        return 0.0;
    }
    rms[a..b].iter().map(|&v| v as f64).sum::<f64>() / (b - a) as f64
}

/// The analysis cache: one postcard file per (content, settings, version) key.
pub mod cache {
    use super::*;

    const FORMAT_VERSION: u32 = 2;

    /// A cache file: the analysis, postcard, in the checksummed container.
    const CACHE_FILE: crate::util::framed::Kind =
        crate::util::framed::Kind { magic: b"CHOREOMU", what: "choreo music analysis cache", format: FORMAT_VERSION };

    pub fn key(content_hash: &str, settings: &MusicSettings) -> String {
        let mut h = crate::util::KeyHasher::new();
        h.add("version", &FORMAT_VERSION.to_le_bytes());
        h.add("content", content_hash.as_bytes());
        h.add("settings", serde_json::to_string(settings).unwrap_or_default().as_bytes());
        h.finish()
    }

    /// A cache file's bytes: the analysis (postcard) in the checksummed container.
    pub fn encode_entry(a: &MusicAnalysis) -> Result<Vec<u8>, postcard::Error> {
        Ok(crate::util::framed::write(CACHE_FILE, &[], &postcard::to_allocvec(a)?))
    }

    /// The analysis a cache file holds; an error for a damaged, truncated or older file.
    pub fn decode_entry(bytes: &[u8]) -> Result<MusicAnalysis, String> {
        let (_, body) = crate::util::framed::read(CACHE_FILE, bytes).map_err(|e| e.to_string())?;
        postcard::from_bytes(body).map_err(|e| e.to_string())
    }

    /// Analyses `path`, reading and writing the cache in `cache_dir` unless `cache_dir` is None.
    pub fn analyze_cached(
        path: &Path,
        settings: &MusicSettings,
        cache_dir: Option<&Path>,
    ) -> Result<MusicAnalysis, MusicError> {
        let Some(dir) = cache_dir else {
            return analyze_file(path, settings);
        };
        let bytes = std::fs::read(path).map_err(|source| decode::DecodeError::Io { path: path.to_owned(), source })?;
        let content = crate::util::content_hash(&bytes);
        drop(bytes);
        let file = dir.join("music").join(format!("{}.postcard", &key(&content, settings)[..32]));
        if let Ok(stored) = std::fs::read(&file) {
            // A damaged, truncated or older cache file is analysed again and rewritten.
            if let Ok(mut a) = decode_entry(&stored) {
                if a.content_hash == content {
                    a.path = path.display().to_string();
                    tracing::debug!("music cache hit for {}", path.display());
                    return Ok(a);
                }
            }
        }
        let a = analyze_overlapped(path, &mut || {}, content, settings)?;
        if let Ok(bytes) = encode_entry(&a) {
            if let Err(e) = crate::util::write_atomic(&file, &bytes) {
                tracing::warn!("cannot write the music cache {}: {e}", file.display());
            }
        }
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_from_phase() {
        let beats: Vec<f64> = (0..11).map(|i| i as f64 * 0.5).collect();
        let rms = vec![1.0f32; 300];
        let bars = make_bars(&beats, 1, 4, &rms, 22050);
        assert_eq!(bars.len(), 2);
        assert_eq!(bars[0].start_s, 0.5);
        assert_eq!(bars[0].end_s, 2.5);
        assert_eq!(bars[0].beats_s.len(), 5);
        assert_eq!(bars[1].end_s, 4.5);
        assert!((bars[0].rms_mean - 1.0).abs() < 1e-12);
    }

    /// The bisection finds the frames a scan over every frame finds, and sums them in the same
    /// order: bit-identical means, including bars between frames and outside the track.
    #[test]
    fn bar_rms_by_bisection_is_the_scan() {
        let scan = |rms: &[f32], rate: u32, start: f64, end: f64| {
            let (mut sum, mut n) = (0.0f64, 0usize);
            for (i, &v) in rms.iter().enumerate() {
                let t = features::frame_time_s(i, rate);
                if t >= start && t < end {
                    sum += v as f64;
                    n += 1;
                }
            }
            if n == 0 { 0.0 } else { sum / n as f64 }
        };
        let rms: Vec<f32> =
            (0..4000).map(|i| ((i as f32 * 0.37).sin() * 0.3 + 0.31) * (1.0 + i as f32 * 1e-4)).collect();
        let hop_s = features::HOP as f64 / 22050.0;
        let mut cases = vec![
            (0.0, 1.0),
            (-1.0, 0.5),
            (90.0, 200.0),
            (200.0, 300.0),
            (3.0, 3.0),
            (5.0, 2.0),
            (hop_s, 2.0 * hop_s),
            (hop_s * 0.999, hop_s * 7.0),
        ];
        for k in 0..200 {
            let start = k as f64 * 0.4313;
            cases.push((start, start + 1.7 + (k % 7) as f64 * 0.11));
        }
        for (start, end) in cases {
            assert_eq!(
                bar_rms_mean(&rms, 22050, start, end).to_bits(),
                scan(&rms, 22050, start, end).to_bits(),
                "[{start}, {end})"
            );
        }
    }

    #[test]
    fn downbeat_follows_accents() {
        // Beats every 20 frames; every 4th beat starting at beat 2 is accented.
        let beats: Vec<usize> = (0..40).map(|i| 10 + 20 * i).collect();
        let mut onset = vec![0.1f32; 900];
        let mut low = vec![-40.0f32; 900];
        for (i, &b) in beats.iter().enumerate() {
            onset[b] = if i % 4 == 2 { 3.0 } else { 1.0 };
            low[b] = if i % 4 == 2 { -10.0 } else { -30.0 };
        }
        assert_eq!(downbeat_phase(&beats, &onset, &low, 4), 2);
    }
}
