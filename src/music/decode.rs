//! Decoding any common audio file to mono f32 at 22050 Hz: symphonia for the codecs, rubato for
//! the resampling.
//!
//! Mixing to mono is the channel mean (librosa's `to_mono`); resampling is an FFT-domain
//! (synchronous) resampler whose filter sits in the same transition band as soxr's HQ preset,
//! which librosa 0.11 uses by default. Output length is `ceil(n * out / in)`, as librosa's.

use std::path::{Path, PathBuf};

use rubato::{FftFixedIn, Resampler};
use symphonia::core::audio::{Audio, GenericAudioBufferRef};
use symphonia::core::codecs::audio::AudioDecoderOptions;
use symphonia::core::codecs::audio::well_known::CODEC_ID_MP3;
use symphonia::core::errors::Error as SymError;
use symphonia::core::formats::probe::Hint;
use symphonia::core::formats::{FormatOptions, TrackType};
use symphonia::core::io::{MediaSourceStream, MediaSourceStreamOptions};
use symphonia::core::meta::MetadataOptions;

/// The analysis sample rate (librosa's default).
pub const ANALYSIS_RATE_HZ: u32 = 22050;

/// The sample rates read (Hz): a header outside them is refused, not resampled (a rate of 0
/// cannot be, and one of 4 GHz or 1 Hz would take gigabytes of memory to resample).
pub const SOURCE_RATES_HZ: std::ops::RangeInclusive<u32> = 4_000..=384_000;

/// Why an audio file could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("{}: cannot read: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: not a recognised audio file ({reason})", path.display())]
    NotAudio { path: PathBuf, reason: String },
    #[error("{}: {message}", path.display())]
    Unsupported { path: PathBuf, message: String },
    #[error("{}: decoding failed: {message}", path.display())]
    Decode { path: PathBuf, message: String },
    #[error("{}: the file holds no audio samples", path.display())]
    Empty { path: PathBuf },
}

/// Decoded audio mixed to mono (the channel mean, librosa's `to_mono`), before resampling.
#[derive(Clone, Debug)]
pub struct DecodedAudio {
    pub sample_rate_hz: u32,
    pub channels: usize,
    /// The channel mean of every sample frame.
    pub mono: Vec<f32>,
    /// True if the stream ended early (a truncated file); what was decoded is kept.
    pub truncated: bool,
    /// Packets that failed to decode and were skipped.
    pub skipped_packets: usize,
}

/// Mono audio at the analysis rate.
#[derive(Clone, Debug)]
pub struct MonoAudio {
    pub samples: Vec<f32>,
    pub sample_rate_hz: u32,
    /// The file's own rate and channel count, for reports.
    pub source_rate_hz: u32,
    pub source_channels: usize,
    pub truncated: bool,
}

/// Decodes a whole file, mixing to mono as it goes (no per-channel copy of the track is kept).
pub fn decode_file(path: &Path) -> Result<DecodedAudio, DecodeError> {
    let mut mono: Vec<f32> = Vec::new();
    let end = decode_stream(path, &mut mono)?;
    Ok(DecodedAudio {
        sample_rate_hz: end.sample_rate_hz,
        channels: end.channels,
        mono,
        truncated: end.truncated,
        skipped_packets: end.skipped_packets,
    })
}

/// How a decoded stream ended.
#[derive(Clone, Copy, Debug)]
pub struct StreamEnd {
    pub sample_rate_hz: u32,
    pub channels: usize,
    pub truncated: bool,
    pub skipped_packets: usize,
}

/// Where [`decode_stream`] puts what it decodes.
pub trait MonoSink {
    /// The container's frame count, when it has one, before any sample.
    fn reserve(&mut self, _frames: usize) {}
    /// One packet's channel mean.
    fn samples(&mut self, rate_hz: u32, channels: usize, mono: &[f32]);
}

impl MonoSink for Vec<f32> {
    fn reserve(&mut self, frames: usize) {
        Vec::reserve(self, frames + 4096);
    }
    fn samples(&mut self, _: u32, _: usize, mono: &[f32]) {
        self.extend_from_slice(mono);
    }
}

/// Decodes a file packet by packet, handing each packet's channel mean to `sink` as it is
/// decoded. The samples are those of [`decode_file`], in order.
pub fn decode_stream(path: &Path, sink: &mut dyn MonoSink) -> Result<StreamEnd, DecodeError> {
    let file = std::fs::File::open(path).map_err(|source| DecodeError::Io { path: path.to_owned(), source })?;
    let mss = MediaSourceStream::new(Box::new(file), MediaSourceStreamOptions::default());
    let mut hint = Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    let mut format = symphonia::default::get_probe()
        .probe(&hint, mss, FormatOptions::default(), MetadataOptions::default())
        .map_err(|e| DecodeError::NotAudio { path: path.to_owned(), reason: e.to_string() })?;
    let track = format
        .default_track(TrackType::Audio)
        .ok_or_else(|| DecodeError::NotAudio { path: path.to_owned(), reason: "no audio track".into() })?;
    let track_id = track.id;
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(|| DecodeError::Unsupported {
            path: path.to_owned(),
            message: "the audio track has no codec parameters".into(),
        })?
        .clone();
    // An MP3 without a LAME/Info tag has no encoder delay to remove, and its length is only an
    // estimate: gapless trimming would cut real audio at the end.
    let gapless = !(params.codec == CODEC_ID_MP3 && track.delay.is_none());
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(&params, &AudioDecoderOptions::default().gapless(gapless))
        .map_err(|e| DecodeError::Unsupported { path: path.to_owned(), message: format!("unsupported codec: {e}") })?;
    let mut sample_rate_hz = params.sample_rate.unwrap_or(0);
    let mut channels = params.channels.as_ref().map(|c| c.count()).unwrap_or(0);
    // The container's frame count, when it has one, sizes the output once (a 3-minute track
    // would otherwise be copied about 20 times as the vector grows). A header is not trusted
    // beyond 2^26 samples (25 minutes at 44.1 kHz): past that the vector grows as it must.
    sink.reserve(track.num_frames.map(|n| n.min(1 << 26) as usize).unwrap_or(0));
    let mut mono: Vec<f32> = Vec::new();
    let mut total = 0usize;
    let mut tmp: Vec<Vec<f32>> = Vec::new();
    let mut truncated = false;
    let mut skipped_packets = 0usize;
    let mut decoded_any = false;
    loop {
        let packet = match format.next_packet() {
            Ok(Some(p)) => p,
            Ok(None) => break,
            Err(SymError::ResetRequired) => break,
            Err(SymError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                truncated = true;
                break;
            }
            Err(e) => {
                if decoded_any {
                    // A damaged tail: keep what was decoded.
                    truncated = true;
                    break;
                }
                return Err(DecodeError::Decode { path: path.to_owned(), message: e.to_string() });
            }
        };
        if packet.track_id != track_id {
            continue;
        }
        let buf = match decoder.decode(&packet) {
            Ok(b) => b,
            Err(SymError::DecodeError(_)) | Err(SymError::IoError(_)) => {
                skipped_packets += 1;
                continue;
            }
            Err(e) => return Err(DecodeError::Decode { path: path.to_owned(), message: e.to_string() }),
        };
        if buf.frames() == 0 {
            continue;
        }
        let rate = buf.spec().rate();
        let ch = buf.spec().channels().count();
        if !SOURCE_RATES_HZ.contains(&rate) {
            return Err(DecodeError::Unsupported {
                path: path.to_owned(),
                message: format!(
                    "a sample rate of {rate} Hz (choreo reads {} to {} Hz)",
                    SOURCE_RATES_HZ.start(),
                    SOURCE_RATES_HZ.end()
                ),
            });
        }
        if decoded_any && (rate != sample_rate_hz || ch != channels) {
            // A chained stream with a different format: stop at the change.
            break;
        }
        sample_rate_hz = rate;
        channels = ch;
        mono.clear();
        match &buf {
            // Vorbis, MP3 and AAC decode to f32 planes: mix them where they are.
            GenericAudioBufferRef::F32(b) => {
                let planes: Vec<&[f32]> = (0..b.num_planes()).filter_map(|i| b.plane(i)).collect();
                mix_into(&mut mono, &planes);
            }
            _ => {
                buf.copy_to_vecs_planar::<f32>(&mut tmp);
                let planes: Vec<&[f32]> = tmp.iter().map(|p| p.as_slice()).collect();
                mix_into(&mut mono, &planes);
            }
        }
        total += mono.len();
        sink.samples(sample_rate_hz, channels, &mono);
        decoded_any = true;
    }
    if total == 0 || sample_rate_hz == 0 {
        return Err(DecodeError::Empty { path: path.to_owned() });
    }
    Ok(StreamEnd { sample_rate_hz, channels, truncated, skipped_packets })
}

/// Appends the channel mean (librosa's `to_mono`: the sum in channel order over n) of planar
/// channels to `out`.
pub fn mix_into(out: &mut Vec<f32>, planes: &[&[f32]]) {
    let len = planes.iter().map(|p| p.len()).min().unwrap_or(0);
    match planes {
        [] => {}
        [a] => out.extend_from_slice(&a[..len]),
        [a, b] => out.extend(a[..len].iter().zip(&b[..len]).map(|(x, y)| (x + y) / 2.0)),
        _ => {
            let n = planes.len() as f32;
            out.extend((0..len).map(|i| planes.iter().map(|p| p[i]).sum::<f32>() / n));
        }
    }
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Resamples mono audio from `rate_in` to `rate_out` with rubato's FFT resampler.
///
/// The filter is about 320 output samples long (a Blackman-Harris windowed sinc, flat to about
/// 0.91 of the output Nyquist frequency, like soxr HQ); the resampler's delay is removed so that
/// output sample `n` is the input at time `n / rate_out`.
/// The resampler refused its input.
#[derive(Debug, thiserror::Error)]
#[error("resampler: {0}")]
pub struct ResampleError(String);

pub fn resample(x: &[f32], rate_in: u32, rate_out: u32) -> Result<Vec<f32>, ResampleError> {
    if rate_in == rate_out || x.is_empty() {
        return Ok(x.to_vec());
    }
    resample_into(x, rate_in, rate_out)
}

fn resample_into(x: &[f32], rate_in: u32, rate_out: u32) -> Result<Vec<f32>, ResampleError> {
    let mut rs = StreamResampler::new(rate_in, rate_out)?;
    rs.push(x)?;
    rs.finish()
}

/// The resampler of [`resample`], fed piece by piece: the same blocks go through the same
/// filter in the same order whatever the pieces, so the output is [`resample`]'s, bit for bit.
pub struct StreamResampler {
    rs: FftFixedIn<f32>,
    chunk: usize,
    pending: Vec<f32>,
    buf: Vec<Vec<f32>>,
    /// The output after the filter's delay (the delay's samples are dropped as they come, so
    /// that the result needs no shift at the end).
    out: Vec<f32>,
    /// Output samples of the delay still to drop.
    skip: usize,
    consumed: usize,
    rate_in: usize,
    rate_out: usize,
}

impl StreamResampler {
    pub fn new(rate_in: u32, rate_out: u32) -> Result<StreamResampler, ResampleError> {
        if rate_in == 0 || rate_out == 0 {
            return Err(ResampleError(format!("cannot resample from {rate_in} Hz to {rate_out} Hz")));
        }
        let (si, so) = (rate_in as usize, rate_out as usize);
        let g = gcd(si, so);
        let (min_in, min_out) = (si / g, so / g);
        let mut k = 320usize.div_ceil(min_out);
        if (k * min_out) % 2 == 1 {
            k += 1;
        }
        // The FFT (and filter) length is `k * min_in` input samples; blocks of many sub-chunks
        // keep the per-call overhead low without changing the filter.
        let sub = (16384 / (k * min_in)).max(1);
        let chunk = k * min_in * sub;
        let rs = FftFixedIn::<f32>::new(si, so, chunk, sub, 1).map_err(|e| ResampleError(e.to_string()))?;
        let delay = rs.output_delay();
        let buf = rs.output_buffer_allocate(true);
        Ok(StreamResampler {
            rs,
            chunk,
            pending: Vec::with_capacity(2 * chunk),
            buf,
            out: Vec::new(),
            skip: delay,
            consumed: 0,
            rate_in: si,
            rate_out: so,
        })
    }

    /// Feeds input samples; every whole block is resampled now.
    pub fn push(&mut self, x: &[f32]) -> Result<(), ResampleError> {
        self.consumed += x.len();
        // Whole blocks straight from `x` when nothing is pending, else through `pending`.
        let mut x = x;
        if !self.pending.is_empty() {
            let need = self.chunk - self.pending.len();
            let take = need.min(x.len());
            self.pending.extend_from_slice(&x[..take]);
            x = &x[take..];
            if self.pending.len() < self.chunk {
                return Ok(());
            }
            let block = std::mem::take(&mut self.pending);
            self.block(&block)?;
            self.pending = block;
            self.pending.clear();
        }
        let mut pos = 0;
        while pos + self.chunk <= x.len() {
            self.block(&x[pos..pos + self.chunk])?;
            pos += self.chunk;
        }
        self.pending.extend_from_slice(&x[pos..]);
        Ok(())
    }

    fn block(&mut self, block: &[f32]) -> Result<(), ResampleError> {
        let input: [&[f32]; 1] = [block];
        let (_, written) =
            self.rs.process_into_buffer(&input[..], &mut self.buf, None).map_err(|e| ResampleError(e.to_string()))?;
        let y = std::mem::take(&mut self.buf);
        self.emit(&y[0][..written]);
        self.buf = y;
        Ok(())
    }

    /// Appends output, dropping what is left of the filter's delay.
    fn emit(&mut self, y: &[f32]) {
        let drop = self.skip.min(y.len());
        self.skip -= drop;
        self.out.extend_from_slice(&y[drop..]);
    }

    /// The output so far that [`StreamResampler::finish`] keeps as it is (after the filter's
    /// delay, and within the length of the input so far).
    pub fn stable(&self) -> &[f32] {
        let bound = (self.consumed as u64 * self.rate_out as u64 / self.rate_in as u64) as usize;
        &self.out[..self.out.len().min(bound)]
    }

    /// The rest of the input, the filter's tail, and the output cut to the input's length.
    pub fn finish(mut self) -> Result<Vec<f32>, ResampleError> {
        let n_out = ((self.consumed as u64 * self.rate_out as u64).div_ceil(self.rate_in as u64)) as usize;
        if !self.pending.is_empty() {
            let block: [&[f32]; 1] = [&self.pending[..]];
            let y = self.rs.process_partial(Some(&block[..]), None).map_err(|e| ResampleError(e.to_string()))?;
            self.emit(&y[0]);
        }
        while self.out.len() < n_out {
            let y = self.rs.process_partial(None::<&[Vec<f32>]>, None).map_err(|e| ResampleError(e.to_string()))?;
            if y[0].is_empty() {
                break;
            }
            self.emit(&y[0]);
        }
        self.out.resize(n_out, 0.0);
        Ok(self.out)
    }
}

/// Decodes, mixes to mono and resamples to [`ANALYSIS_RATE_HZ`].
pub fn load_mono(path: &Path) -> Result<MonoAudio, DecodeError> {
    let t0 = std::time::Instant::now();
    let decoded = decode_file(path)?;
    let t1 = std::time::Instant::now();
    let samples = resample(&decoded.mono, decoded.sample_rate_hz, ANALYSIS_RATE_HZ)
        .map_err(|e| DecodeError::Decode { path: path.to_owned(), message: e.to_string() })?;
    tracing::debug!(
        "{}: decode {:.1} ms, resample {:.1} ms",
        path.display(),
        (t1 - t0).as_secs_f64() * 1e3,
        t1.elapsed().as_secs_f64() * 1e3
    );
    if samples.iter().any(|v| !v.is_finite()) {
        return Err(DecodeError::Decode { path: path.to_owned(), message: "decoded samples are not finite".into() });
    }
    Ok(MonoAudio {
        samples,
        sample_rate_hz: ANALYSIS_RATE_HZ,
        source_rate_hz: decoded.sample_rate_hz,
        source_channels: decoded.channels,
        truncated: decoded.truncated,
    })
}

/// Samples per message from the decoding thread (about 1.5 s at 44.1 kHz).
const BATCH: usize = 65536;

/// [`load_mono`] with the decoding on a second thread: this one runs `first` while the decoder
/// starts, then resamples each batch as it
/// arrives and hands `progress` the samples at the analysis rate that are final so far (a
/// growing prefix of the result), so that the analysis runs while the file is still being
/// decoded. The channel holds at most 8 batches (bounded memory). The result is [`load_mono`]'s,
/// bit for bit.
pub fn load_mono_overlapped(
    path: &Path,
    first: &mut dyn FnMut(),
    progress: &mut dyn FnMut(&[f32]),
) -> Result<MonoAudio, DecodeError> {
    struct ChannelSink {
        tx: std::sync::mpsc::SyncSender<(u32, Vec<f32>)>,
        batch: Vec<f32>,
        rate: u32,
        sending: std::time::Duration,
    }
    impl ChannelSink {
        fn flush(&mut self) {
            if !self.batch.is_empty() {
                // A receiver that has stopped (an error there) only means the rest is not needed.
                let t = std::time::Instant::now();
                let _ = self.tx.send((self.rate, std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH))));
                self.sending += t.elapsed();
            }
        }
    }
    impl MonoSink for ChannelSink {
        fn samples(&mut self, rate_hz: u32, _: usize, mono: &[f32]) {
            self.rate = rate_hz;
            self.batch.extend_from_slice(mono);
            if self.batch.len() >= BATCH {
                self.flush();
            }
        }
    }
    enum Stage {
        Same(Vec<f32>),
        Resample(Box<StreamResampler>),
    }
    let bad = |e: ResampleError| DecodeError::Decode { path: path.to_owned(), message: e.to_string() };
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(u32, Vec<f32>)>(8);
        let decoder = std::thread::Builder::new()
            .name("choreo-decode".into())
            .spawn_scoped(scope, move || {
                let t0 = std::time::Instant::now();
                let mut sink =
                    ChannelSink { tx, batch: Vec::with_capacity(BATCH), rate: 0, sending: std::time::Duration::ZERO };
                let end = decode_stream(path, &mut sink);
                sink.flush();
                tracing::debug!(
                    "{}: decoder thread {:.1} ms, of which sending {:.1} ms (a full channel, or waking the analysis)",
                    path.display(),
                    t0.elapsed().as_secs_f64() * 1e3,
                    sink.sending.as_secs_f64() * 1e3
                );
                end
            })
            .map_err(|e| DecodeError::Decode {
                path: path.to_owned(),
                message: format!("cannot start the decoding thread: {e}"),
            })?;
        // While the decoder starts: whatever the caller needs done before the samples arrive.
        first();
        let mut stage: Option<Stage> = None;
        let mut failed: Option<DecodeError> = None;
        let mut waited = std::time::Duration::ZERO;
        let (mut finite, mut checked) = (true, 0usize);
        loop {
            let t_wait = std::time::Instant::now();
            let Some((rate, piece)) = recv_soon(&rx) else { break };
            waited += t_wait.elapsed();
            if failed.is_some() {
                continue;
            }
            if stage.is_none() {
                stage = Some(if rate == ANALYSIS_RATE_HZ {
                    Stage::Same(Vec::new())
                } else {
                    match StreamResampler::new(rate, ANALYSIS_RATE_HZ) {
                        Ok(r) => Stage::Resample(Box::new(r)),
                        Err(e) => {
                            failed = Some(bad(e));
                            continue;
                        }
                    }
                });
            }
            let so_far: &[f32] = match stage.as_mut() {
                Some(Stage::Same(v)) => {
                    v.extend_from_slice(&piece);
                    v
                }
                Some(Stage::Resample(r)) => match r.push(&piece) {
                    Ok(()) => r.stable(),
                    Err(e) => {
                        failed = Some(bad(e));
                        continue;
                    }
                },
                None => continue,
            };
            // The samples so far are final: check them now rather than the whole track at the end.
            finite &= so_far[checked..].iter().all(|v| v.is_finite());
            checked = so_far.len();
            progress(so_far);
        }
        let end = decoder.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
        let t_end = std::time::Instant::now();
        if let Some(e) = failed {
            return Err(e);
        }
        let samples = match stage {
            Some(Stage::Same(v)) => v,
            Some(Stage::Resample(r)) => (*r).finish().map_err(bad)?,
            None => return Err(DecodeError::Empty { path: path.to_owned() }),
        };
        if !(finite && samples[checked.min(samples.len())..].iter().all(|v| v.is_finite())) {
            return Err(DecodeError::Decode {
                path: path.to_owned(),
                message: "decoded samples are not finite".into(),
            });
        }
        tracing::debug!(
            "{}: waited for the decoder {:.1} ms; resampler tail after the last packet {:.1} ms",
            path.display(),
            waited.as_secs_f64() * 1e3,
            t_end.elapsed().as_secs_f64() * 1e3
        );
        Ok(MonoAudio {
            samples,
            sample_rate_hz: ANALYSIS_RATE_HZ,
            source_rate_hz: end.sample_rate_hz,
            source_channels: end.channels,
            truncated: end.truncated,
        })
    })
}

/// The next message, yielding the core for up to 2 ms before sleeping on the channel: the
/// decoder then finds this thread awake and hands over a batch without a wake-up call (about
/// 20 us each, on the decoding thread, the one that sets the pace). Yielding, not spinning,
/// leaves the core to any other thread that wants it.
fn recv_soon<T>(rx: &std::sync::mpsc::Receiver<T>) -> Option<T> {
    let until = std::time::Instant::now() + std::time::Duration::from_millis(2);
    loop {
        match rx.try_recv() {
            Ok(m) => return Some(m),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => return None,
            Err(std::sync::mpsc::TryRecvError::Empty) if std::time::Instant::now() < until => std::thread::yield_now(),
            Err(std::sync::mpsc::TryRecvError::Empty) => return rx.recv().ok(),
        }
    }
}

/// Writes mono f32 samples as a 16-bit PCM WAV file (atomically). Used for test fixtures and for
/// cutting the music of a clip.
pub fn write_wav_i16(path: &Path, samples: &[f32], rate_hz: u32, channels: u16) -> std::io::Result<()> {
    let data_len = (samples.len() * 2) as u32;
    let mut bytes = Vec::with_capacity(44 + data_len as usize);
    bytes.extend_from_slice(b"RIFF");
    bytes.extend_from_slice(&(36 + data_len).to_le_bytes());
    bytes.extend_from_slice(b"WAVEfmt ");
    bytes.extend_from_slice(&16u32.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes());
    bytes.extend_from_slice(&channels.to_le_bytes());
    bytes.extend_from_slice(&rate_hz.to_le_bytes());
    bytes.extend_from_slice(&(rate_hz * 2 * channels as u32).to_le_bytes());
    bytes.extend_from_slice(&(2 * channels).to_le_bytes());
    bytes.extend_from_slice(&16u16.to_le_bytes());
    bytes.extend_from_slice(b"data");
    bytes.extend_from_slice(&data_len.to_le_bytes());
    for &s in samples {
        let v = (s.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    crate::util::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampler_keeps_time_alignment_and_length() {
        // A Gaussian pulse at 1.0 s must stay at 1.0 s after 44100 -> 22050 and 48000 -> 22050.
        for rate in [44100u32, 48000, 8000, 96000] {
            let n = rate as usize * 2 + 7;
            let x: Vec<f32> = (0..n)
                .map(|i| {
                    let t = i as f64 / rate as f64 - 1.0;
                    (-(t / 0.002).powi(2)).exp() as f32
                })
                .collect();
            let y = resample(&x, rate, 22050).unwrap();
            assert_eq!(y.len(), (n as u64 * 22050).div_ceil(rate as u64) as usize);
            let peak = y.iter().enumerate().fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b }).0;
            let centroid: f64 = {
                let lo = peak.saturating_sub(200);
                let hi = (peak + 200).min(y.len());
                let w: f64 = y[lo..hi].iter().map(|&v| v.max(0.0) as f64).sum();
                y[lo..hi].iter().enumerate().map(|(k, &v)| (lo + k) as f64 * v.max(0.0) as f64).sum::<f64>() / w
            };
            let t = centroid / 22050.0;
            assert!((t - 1.0).abs() < 0.5 / 22050.0 + 1e-5, "rate {rate}: pulse at {t}");
        }
    }

    #[test]
    fn resampler_passes_a_tone_at_unit_gain() {
        let rate = 44100;
        let x: Vec<f32> =
            (0..rate).map(|i| (2.0 * std::f64::consts::PI * 1000.0 * i as f64 / rate as f64).sin() as f32).collect();
        let y = resample(&x, rate, 22050).unwrap();
        let mid = &y[2000..20000];
        let rms = (mid.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / mid.len() as f64).sqrt();
        assert!((rms - 0.5f64.sqrt()).abs() < 1e-3, "{rms}");
    }
}
