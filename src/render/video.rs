//! Where frames go: an ffmpeg process fed raw yuv420p through a pipe (converted here, BT.709,
//! tagged; H.264 + AAC of the music, cut to the clip exactly), an animated GIF with one shared
//! palette, or PNG files.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use super::{RenderError, RenderSettings};

/// The kind of output a path asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    Mp4,
    Gif,
    PngFrames,
    /// `/dev/null`: frames are rendered and read back, then dropped (for benchmarks).
    Discard,
}

impl OutputKind {
    /// The kind a path asks for: `.mp4`/`.m4v`/`.mov`, `.gif`, `/dev/null`, or a name without
    /// an extension (a folder of PNG frames). Any other extension is an error, not a folder
    /// of PNGs named `x.avi/`.
    pub fn of(path: &Path) -> Result<OutputKind, RenderError> {
        if path == Path::new("/dev/null") {
            return Ok(OutputKind::Discard);
        }
        match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
            Some("mp4") | Some("m4v") | Some("mov") => Ok(OutputKind::Mp4),
            Some("gif") => Ok(OutputKind::Gif),
            None => Ok(OutputKind::PngFrames),
            Some(other) => Err(RenderError::Output {
                path: path.to_owned(),
                message: format!(
                    "cannot write .{other}: use .mp4 (or .m4v, .mov) for a video with its music, .gif, or a \
                        name without an extension for a folder of PNG frames"
                ),
            }),
        }
    }
}

/// Checks, before any work, that `out` can be written: its kind is known, no ancestor is a
/// file, and its folder accepts a new file. The error names the path and why.
pub fn check_output(out: &Path) -> Result<OutputKind, RenderError> {
    let kind = OutputKind::of(out)?;
    if kind == OutputKind::Discard {
        return Ok(kind);
    }
    let err = |path: &Path, message: String| RenderError::Output { path: path.to_owned(), message };
    // The folder that will hold the file (for PNG frames, the output folder itself).
    let folder = if kind == OutputKind::PngFrames {
        out.to_path_buf()
    } else {
        out.parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let folder = if folder.as_os_str().is_empty() { PathBuf::from(".") } else { folder };
    // The nearest ancestor that exists must be a folder.
    let mut existing = folder.as_path();
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p,
            _ => {
                existing = Path::new(".");
                break;
            }
        }
    }
    if !existing.is_dir() {
        return Err(err(out, format!("{} is a file, so no folder can be made under it", existing.display())));
    }
    if kind != OutputKind::PngFrames && out.is_dir() {
        return Err(err(out, "is a folder; give a file name".into()));
    }
    std::fs::create_dir_all(&folder)
        .map_err(|e| err(out, format!("cannot create the folder {}: {e}", folder.display())))?;
    let probe = folder.join(format!(".choreo-write-probe.{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| err(out, format!("cannot write into {}: {e}", folder.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(kind)
}

/// A destination for frames.
pub trait FrameSink: Send {
    fn push(&mut self, rgba: &[u8]) -> Result<(), RenderError>;
    /// Stops (`true`) or resumes (`false`) work the sink does apart from `push` (an encoder
    /// process); a no-op for sinks without any.
    fn pause(&mut self, _on: bool) {}
    /// Finishes and moves the result into place.
    fn finish(self: Box<Self>) -> Result<PathBuf, RenderError>;
}

/// The music to mux: a file and the span of it the clip covers.
#[derive(Clone, Debug)]
pub struct AudioSpan {
    pub path: PathBuf,
    pub start_s: f64,
    pub duration_s: f64,
}

/// ffmpeg, fed raw frames on stdin. The child is always reaped: by `finish`, by a failed
/// `push`, or (killed first) when the sink is dropped unfinished; on Linux it is also told to
/// die with this process, so a `kill -9` of choreo leaves no encoder behind.
pub struct FfmpegSink {
    /// None once reaped.
    child: Option<Child>,
    width: usize,
    height: usize,
    /// The frame being written, as yuv420p.
    yuv: Vec<u8>,
    tmp: PathBuf,
    out: PathBuf,
    /// The music as a WAV written for ffmpeg, when it cannot read the file itself.
    wav: Option<PathBuf>,
}

fn ffmpeg_program() -> std::ffi::OsString {
    std::env::var_os("CHOREO_FFMPEG").unwrap_or_else(|| "ffmpeg".into())
}

/// Whether ffmpeg's own demuxers read a music file (probed once per path). They do not read
/// every file symphonia does: ffmpeg 5.1 rejects the header of one shipped Ogg Vorbis track.
fn ffmpeg_reads(path: &Path) -> bool {
    static SEEN: std::sync::Mutex<Vec<(PathBuf, bool)>> = std::sync::Mutex::new(Vec::new());
    if let Some(&(_, ok)) = SEEN.lock().ok().and_then(|v| v.iter().find(|(p, _)| p == path).cloned()).as_ref() {
        return ok;
    }
    let ok = Command::new(ffmpeg_program())
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-i"])
        .arg(path)
        .args(["-t", "0.05", "-f", "null", "-"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if let Ok(mut v) = SEEN.lock() {
        v.push((path.to_owned(), ok));
    }
    ok
}

/// Decodes the span of a music file with symphonia into a 16-bit mono WAV at the file's rate.
fn write_span_wav(span: &AudioSpan, duration_s: f64, wav: &Path) -> Result<(), RenderError> {
    let a = crate::music::decode::decode_file(&span.path)
        .map_err(|e| RenderError::Ffmpeg(format!("the music for the video: {e}")))?;
    let rate = a.sample_rate_hz;
    let first = ((span.start_s.max(0.0) * rate as f64).round() as usize).min(a.mono.len());
    let n = (duration_s * rate as f64).round() as usize;
    let samples: Vec<f32> = (0..n).map(|i| a.mono.get(first + i).copied().unwrap_or(0.0)).collect();
    crate::music::decode::write_wav_i16(wav, &samples, rate, 1)
        .map_err(|e| RenderError::Output { path: wav.to_owned(), message: e.to_string() })
}

/// The frame rate as ffmpeg reads it (a fraction for non-integers).
fn rate_arg(fps: f64) -> String {
    if (fps - fps.round()).abs() < 1e-9 {
        format!("{}", fps.round() as u64)
    } else {
        format!("{}/1000", (fps * 1000.0).round() as u64)
    }
}

impl FfmpegSink {
    pub fn start(
        out: &Path,
        width: u32,
        height: u32,
        fps: f64,
        frames: usize,
        audio: Option<&AudioSpan>,
        settings: &RenderSettings,
    ) -> Result<FfmpegSink, RenderError> {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| RenderError::Output { path: out.to_owned(), message: e.to_string() })?;
        }
        let tmp = crate::util::temp_sibling(out).with_extension("mp4");
        let duration = frames as f64 / fps;
        let mut cmd = Command::new(ffmpeg_program());
        cmd.args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"]);
        // Frames arrive as yuv420p (see `push`): a quarter of the pipe's bytes of RGBA, and no
        // conversion inside ffmpeg.
        cmd.args([
            "-f",
            "rawvideo",
            "-pix_fmt",
            "yuv420p",
            "-s",
            &format!("{width}x{height}"),
            "-framerate",
            &rate_arg(fps),
            "-i",
            "pipe:0",
        ]);
        let mut wav = None;
        if let Some(a) = audio {
            let start_s = if ffmpeg_reads(&a.path) {
                cmd.arg("-i").arg(&a.path);
                a.start_s.max(0.0)
            } else {
                let w = tmp.with_extension("wav");
                tracing::warn!(
                    "{}: ffmpeg cannot read it; the video's music is decoded by symphonia instead (mono)",
                    a.path.display()
                );
                write_span_wav(a, duration, &w)?;
                cmd.arg("-i").arg(&w);
                wav = Some(w);
                0.0
            };
            // Cut the music exactly (sample-accurate in the filter graph, not by seeking).
            cmd.args([
                "-filter:a",
                &format!("atrim=start={start_s:.6}:duration={duration:.6},asetpts=PTS-STARTPTS,apad"),
            ]);
            cmd.args(["-map", "0:v:0", "-map", "1:a:0", "-c:a", "aac", "-b:a", "160k"]);
        }
        cmd.args([
            "-c:v",
            "libx264",
            "-preset",
            &settings.preset,
            "-crf",
            &settings.crf.to_string(),
            "-pix_fmt",
            "yuv420p",
            "-r",
            &rate_arg(fps),
        ]);
        // Say how the colours were encoded, so that players do not guess (BT.601 for SD).
        cmd.args(["-colorspace", "bt709", "-color_primaries", "bt709", "-color_trc", "bt709", "-color_range", "tv"]);
        cmd.args(["-t", &format!("{duration:.6}"), "-movflags", "+faststart", "-f", "mp4"]);
        cmd.arg(&tmp);
        cmd.stdin(Stdio::piped()).stdout(Stdio::null()).stderr(Stdio::piped());
        die_with_parent(&mut cmd);
        let child = cmd.spawn().map_err(|e| {
            if let Some(w) = &wav {
                let _ = std::fs::remove_file(w);
            }
            RenderError::Ffmpeg(format!(
                "cannot start ffmpeg ({e}); install it (apt-get install ffmpeg) or set CHOREO_FFMPEG"
            ))
        })?;
        Ok(FfmpegSink {
            child: Some(child),
            width: width as usize,
            height: height as usize,
            yuv: Vec::new(),
            tmp,
            out: out.to_owned(),
            wav,
        })
    }
}

impl FrameSink for FfmpegSink {
    /// Stops ffmpeg (SIGSTOP) or lets it go on (SIGCONT) on Unix; elsewhere a no-op.
    fn pause(&mut self, on: bool) {
        #[cfg(unix)]
        if let Some(child) = &self.child {
            let Ok(pid) = libc::pid_t::try_from(child.id()) else { return };
            // SAFETY: kill takes plain integers and touches no memory; the pid is the child's
            // own, which cannot be reused while `child` is unreaped.
            unsafe {
                libc::kill(pid, if on { libc::SIGSTOP } else { libc::SIGCONT });
            }
        }
        #[cfg(not(unix))]
        let _ = on;
    }

    fn push(&mut self, rgba: &[u8]) -> Result<(), RenderError> {
        super::post::rgba_to_yuv420p(rgba, self.width, self.height, &mut self.yuv);
        let child = self.child.as_mut().ok_or_else(|| RenderError::Ffmpeg("ffmpeg has exited".into()))?;
        let stdin = child.stdin.as_mut().ok_or_else(|| RenderError::Ffmpeg("ffmpeg closed its input".into()))?;
        if let Err(e) = stdin.write_all(&self.yuv) {
            // ffmpeg stopped reading: its own message says why.
            drop(child.stdin.take());
            let mut said = String::new();
            if let Some(mut err) = child.stderr.take() {
                use std::io::Read;
                let _ = err.read_to_string(&mut said);
            }
            let _ = child.wait();
            self.child = None;
            let said = said.trim();
            self.clean_up();
            return Err(RenderError::Ffmpeg(format!(
                "writing a frame: {e}; ffmpeg said: {}",
                if said.is_empty() { "nothing" } else { &said }
            )));
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<PathBuf, RenderError> {
        let mut child = self.child.take().ok_or_else(|| RenderError::Ffmpeg("ffmpeg has exited".into()))?;
        drop(child.stdin.take());
        let out = child.wait_with_output().map_err(|e| RenderError::Ffmpeg(e.to_string()));
        if let Some(w) = &self.wav {
            let _ = std::fs::remove_file(w);
        }
        let out = out?;
        if !out.status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(RenderError::Ffmpeg(format!(
                "exited with {}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        std::fs::rename(&self.tmp, &self.out)
            .map_err(|e| RenderError::Output { path: self.out.clone(), message: e.to_string() })?;
        Ok(self.out.clone())
    }
}

impl Drop for FfmpegSink {
    /// An unfinished sink (a render that failed part-way) stops and reaps its encoder and
    /// removes its temporaries.
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            drop(child.stdin.take());
            let _ = child.kill();
            let _ = child.wait();
            self.clean_up();
        }
    }
}

/// On Linux, asks the kernel to kill the child when this process dies (PR_SET_PDEATHSIG), so
/// that a killed run leaves no ffmpeg behind. Elsewhere a no-op.
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe, touches no memory of the parent, and runs in the
        // child between fork and exec, which is what pre_exec allows.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

impl FfmpegSink {
    fn clean_up(&self) {
        let _ = std::fs::remove_file(&self.tmp);
        if let Some(w) = &self.wav {
            let _ = std::fs::remove_file(w);
        }
    }
}

/// An animated GIF with one palette for the whole clip (built from sample frames with
/// NeuQuant, then a 32768-entry colour lookup table maps every pixel).
pub struct GifSink {
    encoder: gif::Encoder<std::io::BufWriter<std::fs::File>>,
    lut: Vec<u8>,
    width: u16,
    height: u16,
    fps: f64,
    frames: usize,
    tmp: PathBuf,
    out: PathBuf,
    /// Elapsed centiseconds written so far (delays are rounded so the total stays exact).
    written_cs: u64,
}

impl GifSink {
    pub fn start(out: &Path, width: u32, height: u32, fps: f64, samples: &[Vec<u8>]) -> Result<GifSink, RenderError> {
        let err = |m: String| RenderError::Output { path: out.to_owned(), message: m };
        if width > u16::MAX as u32 || height > u16::MAX as u32 {
            return Err(err("too large for a GIF".into()));
        }
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let mut pixels = Vec::new();
        for s in samples {
            // Every 7th pixel of each sample frame is plenty for a 256-colour palette.
            for px in s.chunks_exact(4).step_by(7) {
                pixels.extend_from_slice(px);
            }
        }
        if pixels.is_empty() {
            pixels.extend_from_slice(&[0, 0, 0, 255]);
        }
        let nq = color_quant::NeuQuant::new(10, 256, &pixels);
        let palette = nq.color_map_rgb();
        let mut lut = vec![0u8; 32 * 32 * 32];
        for r in 0..32u32 {
            for g in 0..32u32 {
                for b in 0..32u32 {
                    let px = [(r * 8 + 4) as u8, (g * 8 + 4) as u8, (b * 8 + 4) as u8, 255];
                    lut[((r << 10) | (g << 5) | b) as usize] = nq.index_of(&px) as u8;
                }
            }
        }
        let tmp = crate::util::temp_sibling(out).with_extension("gif");
        let file = std::fs::File::create(&tmp).map_err(|e| err(e.to_string()))?;
        let mut encoder = gif::Encoder::new(std::io::BufWriter::new(file), width as u16, height as u16, &palette)
            .map_err(|e| err(e.to_string()))?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| err(e.to_string()))?;
        Ok(GifSink {
            encoder,
            lut,
            width: width as u16,
            height: height as u16,
            fps,
            frames: 0,
            tmp,
            out: out.to_owned(),
            written_cs: 0,
        })
    }
}

impl FrameSink for GifSink {
    fn push(&mut self, rgba: &[u8]) -> Result<(), RenderError> {
        let indices: Vec<u8> = rgba
            .chunks_exact(4)
            .map(|p| self.lut[(((p[0] as usize) >> 3) << 10) | (((p[1] as usize) >> 3) << 5) | ((p[2] as usize) >> 3)])
            .collect();
        self.frames += 1;
        let target_cs = (self.frames as f64 * 100.0 / self.fps).round() as u64;
        let delay = (target_cs - self.written_cs).max(1);
        self.written_cs += delay;
        let frame = gif::Frame {
            width: self.width,
            height: self.height,
            delay: delay as u16,
            buffer: std::borrow::Cow::Owned(indices),
            ..Default::default()
        };
        self.encoder
            .write_frame(&frame)
            .map_err(|e| RenderError::Output { path: self.out.clone(), message: e.to_string() })
    }

    fn finish(self: Box<Self>) -> Result<PathBuf, RenderError> {
        let out = self.out.clone();
        let tmp = self.tmp.clone();
        let writer =
            self.encoder.into_inner().map_err(|e| RenderError::Output { path: out.clone(), message: e.to_string() })?;
        let file =
            writer.into_inner().map_err(|e| RenderError::Output { path: out.clone(), message: e.to_string() })?;
        file.sync_data().map_err(|e| RenderError::Output { path: out.clone(), message: e.to_string() })?;
        std::fs::rename(&tmp, &out).map_err(|e| RenderError::Output { path: out.clone(), message: e.to_string() })?;
        Ok(out)
    }
}

/// PNG frames `frame_00000.png`, ... in a folder, each written atomically.
pub struct PngSink {
    dir: PathBuf,
    width: u32,
    height: u32,
    next: usize,
}

impl PngSink {
    pub fn start(dir: &Path, width: u32, height: u32) -> Result<PngSink, RenderError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| RenderError::Output { path: dir.to_owned(), message: e.to_string() })?;
        Ok(PngSink { dir: dir.to_owned(), width, height, next: 0 })
    }
}

/// Encodes RGBA as PNG bytes.
pub fn encode_png(rgba: &[u8], width: u32, height: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header()?;
        w.write_image_data(rgba)?;
        w.finish()?;
    }
    Ok(bytes)
}

impl FrameSink for PngSink {
    fn push(&mut self, rgba: &[u8]) -> Result<(), RenderError> {
        let path = self.dir.join(format!("frame_{:05}.png", self.next));
        self.next += 1;
        let bytes = encode_png(rgba, self.width, self.height)
            .map_err(|e| RenderError::Output { path: path.clone(), message: e.to_string() })?;
        crate::util::write_atomic(&path, &bytes).map_err(|e| RenderError::Output { path, message: e.to_string() })
    }

    fn finish(self: Box<Self>) -> Result<PathBuf, RenderError> {
        Ok(self.dir.clone())
    }
}

/// Drops frames (render and readback only).
pub struct DiscardSink;

impl FrameSink for DiscardSink {
    fn push(&mut self, _rgba: &[u8]) -> Result<(), RenderError> {
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<PathBuf, RenderError> {
        Ok(PathBuf::from("/dev/null"))
    }
}
