//! Headless rendering: dance videos with their music, GIFs, PNG frames, the candidate grid.
//!
//! 1. [`scene::prepare`]: resample each dancer at the video rate, floor under the feet.
//! 2. [`scene::camera_path`]: a camera that keeps every visible point in frame on every frame.
//! 3. [`gpu::SceneRenderer`]: wgpu on whatever adapter exists (a GPU, or Mesa's lavapipe on a
//!    CPU machine), no window or surface; capsule limbs, joints, a grid floor with soft blob
//!    shadows; frames read back through a ring of buffers while later frames render.
//! 4. [`post`]: FXAA where the dancers are, on the CPU (the read-back alpha is a geometry mask).
//! 5. [`text`]: the bar/beat counter and labels, drawn on the CPU.
//! 6. [`video`]: ffmpeg (H.264 yuv420p converted here, BT.709 and tagged; AAC of the music cut
//!    to the clip), GIF, or PNGs. Stages 4 to 6 run on their own thread, so rendering, readback
//!    and encoding overlap.

pub mod gpu;
pub mod poses;
pub mod post;
pub mod scene;
pub mod text;
pub mod video;

use serde::{Deserialize, Serialize};

/// How the camera follows the dancers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraMode {
    /// Tracks the dancers' centre, smoothed, keeping them large in the frame.
    Follow,
    /// One position for the whole clip, framing everything the dancers cover.
    Fixed,
}

/// How edges are anti-aliased (`[render] antialias`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Antialias {
    /// FXAA on the CPU after readback, on the dancers' edges only ([`post::fxaa`]); the floor
    /// and shadows are antialiased by their shaders. The default. (`"auto"`, an older name
    /// that did the same, is read as this.)
    #[serde(alias = "auto")]
    Fxaa,
    /// 4x multisampling in the scene pass, no FXAA.
    Msaa4,
    /// Neither (aliased edges; the fastest).
    None,
}

impl RenderSettings {
    /// MSAA samples for the scene pass (1 or 4).
    pub fn msaa_samples(&self) -> u32 {
        if self.antialias == Antialias::Msaa4 { 4 } else { 1 }
    }

    /// Whether frames get FXAA after readback ([`post::fxaa`]).
    pub fn fxaa(&self) -> bool {
        self.antialias == Antialias::Fxaa
    }
}

/// Settings of the renderer (`[render]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// Frame size, pixels. Default 640 x 360.
    pub width: u32,
    pub height: u32,
    /// Video frame rate. Default 30.
    pub fps: f64,
    /// `"follow"` (default) or `"fixed"`.
    pub camera: CameraMode,
    /// Colour feet that touch the floor. Default true.
    pub foot_contact: bool,
    /// Draw the bar/beat counter. Default true.
    pub overlay: bool,
    /// Edge anti-aliasing: `"fxaa"` (default): FXAA on the CPU after readback, where the
    /// dancers are (the floor's lines are filtered by its shader; see [`post::fxaa`]);
    /// `"msaa4"` (4x multisampling in the scene pass, the sharpest and, on a CPU rasterizer,
    /// the slowest), or `"none"`. `"auto"` is read as `"fxaa"`.
    pub antialias: Antialias,
    /// x264 constant rate factor. Default 20.
    pub crf: u32,
    /// x264 preset. Default "superfast" (about 2 Mbit/s at 720p for these scenes).
    pub preset: String,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 640,
            height: 360,
            fps: 30.0,
            camera: CameraMode::Follow,
            foot_contact: true,
            overlay: true,
            antialias: Antialias::Fxaa,
            crf: 20,
            preset: "superfast".into(),
        }
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if self.width < 16 || self.height < 16 || self.width > 8192 || self.height > 8192 {
            return Err(format!("render size {}x{} must lie within 16..8192", self.width, self.height).into());
        }
        if !(self.fps > 0.0 && self.fps <= 240.0) {
            return Err(format!("render.fps must lie in (0, 240], got {}", self.fps).into());
        }
        crate::util::toml_file::in_range("render.crf", self.crf, 0, 51)?;
        if self.width % 2 == 1 || self.height % 2 == 1 {
            return Err(format!("render size {}x{} must be even (H.264 yuv420p)", self.width, self.height).into());
        }
        Ok(())
    }
}

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;

use video::{AudioSpan, FrameSink, OutputKind};

/// One dancer to draw: world positions (metres, Y up) of its points per frame.
#[derive(Clone, Debug)]
pub struct Actor<'a> {
    /// `frames * joints` positions, frame-major (joints and end sites).
    pub positions: Cow<'a, [Vec3]>,
    pub joints: usize,
    /// Parent of each point (None for the root): the limbs drawn.
    pub parents: Vec<Option<usize>>,
    /// Points drawn as feet (coloured when in contact with the floor).
    pub feet: Vec<usize>,
    /// Points not drawn (fingers, eyes), for a clean figure.
    pub hidden: Vec<bool>,
    pub frame_time_s: f64,
    pub label: Option<String>,
}

/// A clip to render: one or more dancers over a stretch of music.
#[derive(Clone, Debug)]
pub struct Clip<'a> {
    pub actors: Vec<Actor<'a>>,
    /// Music time of the clip's first frame, seconds (where the audio starts).
    pub start_s: f64,
    /// Length of the clip, seconds (the video is exactly this long, to the frame).
    pub duration_s: f64,
    /// Bar starts and beats in music time, for the counter overlay.
    pub bars_s: Vec<f64>,
    pub beats_s: Vec<f64>,
    pub title: Option<String>,
}

/// What a render produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderReport {
    pub path: PathBuf,
    pub frames: usize,
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    /// The adapter used, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)".
    pub adapter: String,
    pub wall_s: f64,
}

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter found: {0}. On a CPU machine install Mesa's Vulkan drivers (apt-get install \
            mesa-vulkan-drivers) so that lavapipe is available"
    )]
    NoAdapter(String),
    #[error("graphics device: {0}")]
    Device(String),
    #[error("ffmpeg: {0}")]
    Ffmpeg(String),
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },
    #[error("nothing to render: {0}")]
    Empty(String),
}

/// Hidden points (fingers, eyes, and end sites below them) and feet of a skeleton's points, by
/// the figure's patterns and joint map.
fn point_flags(
    skeleton: &crate::motion::skeleton::Skeleton,
    parents: &[Option<usize>],
    figure: &crate::motion::Figure,
) -> (Vec<bool>, Vec<usize>) {
    let nj = skeleton.num_joints();
    let mut hidden: Vec<bool> = skeleton
        .joints
        .iter()
        .map(|j| figure.hidden_joints.iter().any(|p| crate::motion::manifest::glob_match(p, &j.name)))
        .collect();
    for p in parents.iter().skip(nj) {
        hidden.push(p.is_some_and(|pj| hidden[pj]));
    }
    // Feet by the figure's joint map (each part alone, so a skeleton missing other parts keeps
    // its feet); points past this actor's own (end sites it does not carry) are dropped.
    let names = crate::motion::joint_map::point_names(skeleton);
    let map = &figure.joint_map;
    let find = |cands: &[String]| cands.iter().find_map(|c| names.iter().position(|n| n == c));
    let feet = [&map.l_ankle, &map.r_ankle, &map.l_toe, &map.r_toe]
        .into_iter()
        .filter_map(|c| find(c))
        .filter(|&p| p < parents.len())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    (hidden, feet)
}

/// An actor from a skeleton's channel values (joints and end sites placed by FK).
#[allow(clippy::too_many_arguments)]
pub fn channels_actor(
    skeleton: &crate::motion::skeleton::Skeleton,
    channels: &[f32],
    frames: usize,
    frame_time_s: f64,
    unit_scale: f64,
    up: crate::motion::skeleton::UpAxis,
    figure: &crate::motion::Figure,
    label: Option<String>,
) -> Actor<'static> {
    let (positions, parents) =
        crate::motion::skeleton::forward_kinematics_with_end_sites(skeleton, channels, frames, unit_scale, up);
    points_actor(skeleton, positions, parents, frame_time_s, figure, label)
}

/// An actor from a skeleton's points already placed (joints, then end sites, per frame).
pub fn points_actor<'a>(
    skeleton: &crate::motion::skeleton::Skeleton,
    positions: impl Into<Cow<'a, [glam::Vec3]>>,
    parents: Vec<Option<usize>>,
    frame_time_s: f64,
    figure: &crate::motion::Figure,
    label: Option<String>,
) -> Actor<'a> {
    let (hidden, feet) = point_flags(skeleton, &parents, figure);
    Actor { joints: parents.len(), positions: positions.into(), parents, feet, hidden, frame_time_s, label }
}

/// The actor for a synthesized dance.
pub fn dance_actor(dance: &crate::synthesis::Dance, label: Option<String>) -> Actor<'static> {
    channels_actor(
        &dance.skeleton,
        &dance.channels,
        dance.frames,
        dance.frame_time_s,
        dance.unit_scale,
        dance.up_axis,
        &dance.figure,
        label,
    )
}

/// The actor for a database take (optionally a frame range of it).
pub fn take_actor(
    db: &crate::motion::MotionDatabase,
    take: usize,
    frames: std::ops::Range<usize>,
    label: Option<String>,
) -> Actor<'static> {
    let t = &db.takes[take];
    let skel = &db.skeletons[t.skeleton];
    let nc = skel.num_channels;
    let ch = &t.channels[frames.start * nc..frames.end * nc];
    channels_actor(skel, ch, frames.len(), t.frame_time_s, t.unit_scale, t.up_axis, &db.figure(), label)
}

/// The clip of a synthesized dance over its music (bars and beats for the counter).
pub fn dance_clip<'a>(
    dance: &'a crate::synthesis::Dance,
    music: &crate::music::MusicAnalysis,
    title: Option<String>,
) -> Clip<'a> {
    dancers_clip(&[dance], music, title)
}

/// [`dance_clip`] for dancers with the same frames (a couple: leader, follower), drawn in one
/// scene, each in its own colour.
pub fn dancers_clip<'a>(
    dancers: &[&'a crate::synthesis::Dance],
    music: &crate::music::MusicAnalysis,
    title: Option<String>,
) -> Clip<'a> {
    let dance = dancers[0];
    Clip {
        actors: dancers.iter().map(|d| dance_actor(d, None)).collect(),
        start_s: dance.start_s,
        duration_s: dance.frames as f64 * dance.frame_time_s,
        bars_s: music.bars.iter().map(|b| b.start_s).collect(),
        beats_s: music.beats_s.clone(),
        title,
    }
}

/// A clip of the whole song, from its first sample to its last, for one dancer or a couple
/// (dances with the same frames): each dancer holds its first pose before the dance starts and
/// its last after it ends, so the video carries the song's intro and ending with the music.
pub fn whole_song_clip(
    dances: &[&crate::synthesis::Dance],
    music: &crate::music::MusicAnalysis,
    title: Option<String>,
) -> Clip<'static> {
    let Some(first) = dances.first() else {
        return Clip { actors: vec![], start_s: 0.0, duration_s: 0.0, bars_s: vec![], beats_s: vec![], title };
    };
    let ft = first.frame_time_s;
    // Whole frames before the dance: the clip starts less than a frame after the song does.
    let before = (first.start_s.max(0.0) / ft).floor() as usize;
    let start_s = first.start_s - before as f64 * ft;
    let danced_end = first.start_s + first.frames as f64 * ft;
    let after = ((music.duration_s - danced_end).max(0.0) / ft).ceil() as usize;
    let actors = dances
        .iter()
        .map(|d| {
            let a = dance_actor(d, None);
            let j = a.joints;
            let frames = a.positions.len() / j.max(1);
            let mut held = Vec::with_capacity((frames + before + after) * j);
            if frames > 0 {
                for _ in 0..before {
                    held.extend_from_slice(&a.positions[..j]);
                }
                held.extend_from_slice(&a.positions);
                for _ in 0..after {
                    held.extend_from_slice(&a.positions[(frames - 1) * j..]);
                }
            }
            Actor { positions: Cow::Owned(held), ..a }
        })
        .collect();
    Clip {
        actors,
        start_s,
        duration_s: (music.duration_s - start_s).max(ft),
        bars_s: music.bars.iter().map(|b| b.start_s).collect(),
        beats_s: music.beats_s.clone(),
        title,
    }
}

/// Everything the overlay needs, owned, for the encoding thread.
#[derive(Clone)]
struct Overlay {
    width: u32,
    height: u32,
    fps: f64,
    start_s: f64,
    bars_s: Vec<f64>,
    beats_s: Vec<f64>,
    counter: bool,
    /// Per cell: region and label (bottom left of the cell).
    labels: Vec<([u32; 4], String)>,
    title: Option<String>,
    /// Where the title goes: bottom right of the frame, or top right where cell labels sit at
    /// the bottom of every cell (the candidate grid), so that it covers none of them.
    title_at_top: bool,
}

impl Overlay {
    fn apply(&self, painter: &text::TextPainter, f: usize, img: &mut [u8]) {
        let (w, h) = (self.width, self.height);
        let t = self.start_s + f as f64 / self.fps;
        if self.counter && !self.bars_s.is_empty() {
            let bar = self.bars_s.partition_point(|&b| b <= t + 1e-9);
            if bar > 0 {
                let bar_start = self.bars_s[bar - 1];
                let i0 = self.beats_s.partition_point(|&b| b < bar_start - 1e-6);
                let cur = self.beats_s.partition_point(|&b| b <= t + 1e-9);
                let beat_in_bar = cur.saturating_sub(i0 + 1).min(3);
                let since = cur.checked_sub(1).map(|i| t - self.beats_s[i]).unwrap_or(1.0);
                let pulse = (-(since / 0.12)).exp() as f32;
                text::draw_counter(painter, img, w, h, [0, 0, w, h], bar - 1, beat_in_bar, 4, pulse);
            }
        }
        for (region, label) in &self.labels {
            let s = (region[3] as f32 / 14.0).clamp(10.0, 22.0);
            let x = region[0] as f32 + s * 0.6;
            let y = (region[1] + region[3]) as f32 - s * 0.7;
            let lw = painter.width(label, s);
            text::shade_rect(
                img,
                w,
                h,
                (x - s * 0.3) as i32,
                (y - s * 1.05) as i32,
                (x + lw + s * 0.3) as i32,
                (y + s * 0.35) as i32,
                0.4,
            );
            painter.draw(img, w, h, x, y, s, label, [255, 255, 255]);
        }
        if let Some(title) = &self.title {
            let s = (h as f32 / 24.0).clamp(10.0, 26.0);
            let tw = painter.width(title, s);
            let x = w as f32 - tw - s * 0.8;
            let y = if self.title_at_top { s * 1.6 } else { h as f32 - s * 0.8 };
            text::shade_rect(
                img,
                w,
                h,
                (x - s * 0.3) as i32,
                (y - s * 1.05) as i32,
                (x + tw + s * 0.3) as i32,
                (y + s * 0.35) as i32,
                0.35,
            );
            painter.draw(img, w, h, x, y, s, title, [255, 255, 255]);
        }
    }
}

/// The CPU stages of every frame after readback, in order: FXAA, then the overlay (text is
/// drawn anti-aliased already and must not be smoothed again).
struct Finisher {
    post: post::Post,
    painter: Option<text::TextPainter>,
    overlay: Overlay,
}

impl Finisher {
    fn new(settings: &RenderSettings, overlay: Overlay) -> Finisher {
        Finisher {
            post: post::Post::new(settings.width as usize, settings.height as usize, settings.fxaa()),
            painter: text::TextPainter::new(),
            overlay,
        }
    }

    fn apply(&mut self, f: usize, img: &mut Vec<u8>) {
        self.post.apply(img);
        if let Some(p) = &self.painter {
            self.overlay.apply(p, f, img);
        }
    }
}

/// A cell of a render: dancers and their camera, drawn into one viewport.
struct Cell {
    actors: Vec<scene::PreparedActor>,
    path: scene::CameraPath,
    viewport: [u32; 4],
}

fn open_sink(
    kind: OutputKind,
    out: &Path,
    width: u32,
    height: u32,
    fps: f64,
    frames: usize,
    audio: Option<&AudioSpan>,
    settings: &RenderSettings,
    samples: &[Vec<u8>],
) -> Result<Box<dyn FrameSink>, RenderError> {
    Ok(match kind {
        OutputKind::Mp4 => Box::new(video::FfmpegSink::start(out, width, height, fps, frames, audio, settings)?),
        OutputKind::Gif => Box::new(video::GifSink::start(out, width, height, fps, samples)?),
        OutputKind::PngFrames => Box::new(video::PngSink::start(out, width, height)?),
        OutputKind::Discard => Box::new(video::DiscardSink),
    })
}

/// Renders cells frame by frame into a sink: GPU frames in flight while the encoder thread
/// draws overlays and encodes.
fn render_cells(
    cells: &[Cell],
    frames: usize,
    overlay: Overlay,
    audio: Option<AudioSpan>,
    out: &Path,
    settings: &RenderSettings,
    progress: &dyn Fn(f64),
    give_way: Option<GiveWay>,
) -> Result<RenderReport, RenderError> {
    let t0 = Instant::now();
    let kind = video::check_output(out)?;
    let gpu = gpu::Gpu::new()?;
    let mut renderer = gpu::SceneRenderer::new(gpu, settings.width, settings.height, settings.msaa_samples())?;
    let adapter = renderer.adapter_name().to_string();
    let mut finisher = Finisher::new(settings, overlay);
    let views = |f: usize| -> Vec<gpu::ViewDraw> {
        cells.iter().map(|c| scene::build_view(&c.actors, &c.path, f, c.viewport, settings.foot_contact)).collect()
    };
    // A GIF needs its palette first: sample a few frames.
    let mut samples = Vec::new();
    if kind == OutputKind::Gif {
        for k in 0..8.min(frames) {
            let f = k * frames / 8.min(frames);
            let ticket = renderer.submit(&views(f))?;
            let mut img = Vec::new();
            renderer.read(ticket, &mut img)?;
            finisher.apply(f, &mut img);
            samples.push(img);
        }
    }
    let sink = open_sink(
        kind,
        out,
        settings.width,
        settings.height,
        settings.fps,
        frames,
        audio.as_ref(),
        settings,
        &samples,
    )?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, Vec<u8>)>(4);
    let (back_tx, back_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let encoder_give_way = give_way.clone();
    let encoder = std::thread::spawn(move || -> Result<PathBuf, RenderError> {
        let mut sink = sink;
        for (f, mut img) in rx {
            if let Some(g) = encoder_give_way.as_ref().filter(|g| (g.busy)()) {
                sink.pause(true);
                g.wait();
                sink.pause(false);
            }
            finisher.apply(f, &mut img);
            sink.push(&img)?;
            let _ = back_tx.send(img);
        }
        sink.finish()
    });
    let mut in_flight = std::collections::VecDeque::new();
    let mut send_err = None;
    let result = (|| -> Result<(), RenderError> {
        for f in 0..frames {
            if in_flight.len() + 1 >= renderer.ring_len() {
                let (fi, ticket) = in_flight.pop_front().expect("in flight");
                let mut img = back_rx.try_recv().unwrap_or_default();
                renderer.read(ticket, &mut img)?;
                if tx.send((fi, img)).is_err() {
                    send_err = Some(());
                    return Ok(());
                }
            }
            if let Some(g) = &give_way {
                g.wait();
            }
            in_flight.push_back((f, renderer.submit(&views(f))?));
            progress(f as f64 / frames as f64);
        }
        while let Some((fi, ticket)) = in_flight.pop_front() {
            let mut img = back_rx.try_recv().unwrap_or_default();
            renderer.read(ticket, &mut img)?;
            if tx.send((fi, img)).is_err() {
                send_err = Some(());
                return Ok(());
            }
        }
        Ok(())
    })();
    drop(tx);
    let written = encoder.join().map_err(|_| RenderError::Device("the encoding thread panicked".into()))?;
    result?;
    let path = written?;
    let _ = send_err;
    Ok(RenderReport {
        path,
        frames,
        fps: settings.fps,
        width: settings.width,
        height: settings.height,
        adapter,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn frame_count(duration_s: f64, fps: f64) -> usize {
    (duration_s * fps).round().max(1.0) as usize
}

/// Renders a clip to `out`: `.mp4` (H.264 yuv420p + AAC of the music), `.gif`, or a folder of
/// PNG frames (any other path). The video is `round(duration * fps)` frames long and its audio
/// is the music from `clip.start_s` for exactly that long.
pub fn render_clip(
    clip: &Clip,
    music: Option<&Path>,
    out: &Path,
    settings: &RenderSettings,
) -> Result<RenderReport, RenderError> {
    render_clip_with_progress(clip, music, out, settings, &|_| {}, None)
}

/// What a background render gives way to: while `busy` says so, the render waits before its
/// next frame, the encoder thread before its next, and the encoder process (ffmpeg) is
/// stopped, each for at most `max_wait` at a time (so a render always finishes). What
/// `choreo serve` passes for its exports: an interactive request then has the cores (and
/// their caches) to itself.
#[derive(Clone)]
pub struct GiveWay {
    pub busy: std::sync::Arc<dyn Fn() -> bool + Send + Sync>,
    pub max_wait: std::time::Duration,
}

impl GiveWay {
    /// Waits while `busy`, at most `max_wait`.
    fn wait(&self) {
        let t0 = Instant::now();
        while (self.busy)() && t0.elapsed() < self.max_wait {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
}

/// [`render_clip`], telling `progress` the share of frames drawn (0 to 1) as it goes, and
/// giving way to other work where `give_way` says ([`GiveWay`]).
pub fn render_clip_with_progress(
    clip: &Clip,
    music: Option<&Path>,
    out: &Path,
    settings: &RenderSettings,
    progress: &dyn Fn(f64),
    give_way: Option<GiveWay>,
) -> Result<RenderReport, RenderError> {
    settings.validate().map_err(|m| RenderError::Output { path: out.to_owned(), message: m.to_string() })?;
    if clip.actors.is_empty() {
        return Err(RenderError::Empty("no dancers".into()));
    }
    if !(clip.duration_s > 0.0) {
        return Err(RenderError::Empty("the clip has no length".into()));
    }
    let frames = frame_count(clip.duration_s, settings.fps);
    let actors = scene::prepare(&clip.actors, settings.fps, frames);
    let path = scene::camera_path(&actors, settings.width as f32 / settings.height as f32, settings.camera);
    let cells = vec![Cell { actors, path, viewport: [0, 0, settings.width, settings.height] }];
    let labels = clip.actors.iter().filter_map(|a| a.label.clone()).collect::<Vec<_>>();
    let overlay = Overlay {
        width: settings.width,
        height: settings.height,
        fps: settings.fps,
        start_s: clip.start_s,
        bars_s: clip.bars_s.clone(),
        beats_s: clip.beats_s.clone(),
        counter: settings.overlay,
        labels: if labels.is_empty() || !settings.overlay {
            vec![]
        } else {
            vec![([0, 0, settings.width, settings.height], labels.join(" + "))]
        },
        title: clip.title.clone().filter(|_| settings.overlay),
        title_at_top: false,
    };
    let audio = music.map(|p| AudioSpan {
        path: p.to_owned(),
        start_s: clip.start_s,
        duration_s: frames as f64 / settings.fps,
    });
    render_cells(&cells, frames, overlay, audio, out, settings, progress, give_way)
}

/// Renders up to 6 clips side by side (2 rows x 3 columns) over the same music, each labelled:
/// the candidate preview of the paper's Fig. 2. All clips share the first clip's timing.
pub fn render_grid(
    clips: &[(Clip, String)],
    music: Option<&Path>,
    out: &Path,
    settings: &RenderSettings,
) -> Result<RenderReport, RenderError> {
    settings.validate().map_err(|m| RenderError::Output { path: out.to_owned(), message: m.to_string() })?;
    let Some((first, _)) = clips.first() else { return Err(RenderError::Empty("no candidates".into())) };
    let frames = frame_count(first.duration_s, settings.fps);
    let (cols, rows) = (3u32, 2u32);
    let cw = settings.width / cols;
    let ch = settings.height / rows;
    let mut cells = Vec::new();
    let mut labels = Vec::new();
    for (i, (clip, label)) in clips.iter().take(6).enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let viewport = [c * cw, r * ch, cw, ch];
        let actors = scene::prepare(&clip.actors, settings.fps, frames);
        let path = scene::camera_path(&actors, cw as f32 / ch as f32, settings.camera);
        cells.push(Cell { actors, path, viewport });
        labels.push((viewport, label.clone()));
    }
    let overlay = Overlay {
        width: settings.width,
        height: settings.height,
        fps: settings.fps,
        start_s: first.start_s,
        bars_s: first.bars_s.clone(),
        beats_s: first.beats_s.clone(),
        counter: settings.overlay,
        labels,
        title: first.title.clone().filter(|_| settings.overlay),
        title_at_top: true,
    };
    let audio = music.map(|p| AudioSpan {
        path: p.to_owned(),
        start_s: first.start_s,
        duration_s: frames as f64 / settings.fps,
    });
    render_cells(&cells, frames, overlay, audio, out, settings, &|_| {}, None)
}

/// Renders one frame of a clip to RGBA (for image tests and previews).
pub fn render_still(clip: &Clip, frame: usize, settings: &RenderSettings) -> Result<(Vec<u8>, String), RenderError> {
    let frames = frame_count(clip.duration_s, settings.fps);
    let actors = scene::prepare(&clip.actors, settings.fps, frames);
    let path = scene::camera_path(&actors, settings.width as f32 / settings.height as f32, settings.camera);
    let gpu = gpu::Gpu::new()?;
    let mut renderer = gpu::SceneRenderer::new(gpu, settings.width, settings.height, settings.msaa_samples())?;
    let view = scene::build_view(
        &actors,
        &path,
        frame.min(frames - 1),
        [0, 0, settings.width, settings.height],
        settings.foot_contact,
    );
    let ticket = renderer.submit(&[view])?;
    let mut img = Vec::new();
    renderer.read(ticket, &mut img)?;
    post::Post::new(settings.width as usize, settings.height as usize, settings.fxaa()).apply(&mut img);
    Ok((img, renderer.adapter_name().to_string()))
}

#[cfg(test)]
mod settings_tests {
    use super::*;

    /// `"auto"` was a second name for FXAA; old configs keep reading, as FXAA.
    #[test]
    fn antialias_names() {
        #[derive(serde::Deserialize)]
        struct W {
            antialias: Antialias,
        }
        for (name, want) in [
            ("fxaa", Antialias::Fxaa),
            ("auto", Antialias::Fxaa),
            ("msaa4", Antialias::Msaa4),
            ("none", Antialias::None),
        ] {
            assert_eq!(toml::from_str::<W>(&format!("antialias = \"{name}\"")).unwrap().antialias, want);
        }
        assert!(RenderSettings::default().fxaa() && RenderSettings::default().msaa_samples() == 1);
        assert!(toml::from_str::<W>("antialias = \"smaa\"").is_err());
    }
}
