//! Headless rendering: dance videos with their music, GIFs, PNG frames, the candidate grid.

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
    /// Multisample anti-aliasing samples (1 or 4). Default 4.
    pub msaa: u32,
    /// x264 constant rate factor. Default 20.
    pub crf: u32,
    /// x264 preset. Default "veryfast".
    pub preset: String,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self { width: 640, height: 360, fps: 30.0, camera: CameraMode::Follow, foot_contact: true, overlay: true, msaa: 4, crf: 20, preset: "veryfast".into() }
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.width < 16 || self.height < 16 || self.width > 8192 || self.height > 8192 {
            return Err(format!("render size {}x{} must lie within 16..8192", self.width, self.height));
        }
        if !(self.fps > 0.0 && self.fps <= 240.0) {
            return Err(format!("render.fps must lie in (0, 240], got {}", self.fps));
        }
        if self.msaa != 1 && self.msaa != 4 {
            return Err(format!("render.msaa must be 1 or 4, got {}", self.msaa));
        }
        Ok(())
    }
}

use std::path::{Path, PathBuf};

use glam::Vec3;

/// One dancer to draw: world joint positions (metres, Y up) per frame.
#[derive(Clone, Debug)]
pub struct Actor<'a> {
    /// `frames * joints` positions, frame-major.
    pub positions: &'a [Vec3],
    pub joints: usize,
    /// Parent of each joint (None for the root): the limbs drawn.
    pub parents: Vec<Option<usize>>,
    /// Joints drawn as feet (coloured when in contact with the floor).
    pub feet: Vec<usize>,
    /// Joints not drawn (fingers, eyes), for a clean figure.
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
    /// Length of the clip, seconds (the video is exactly this long).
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
    /// The adapter used ("llvmpipe (LLVM ...), Vulkan, Cpu", or a GPU's name).
    pub adapter: String,
    pub wall_s: f64,
}

/// Why rendering failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no graphics adapter found: {0}. On a CPU machine install Mesa's Vulkan drivers (apt-get install mesa-vulkan-drivers) so that lavapipe is available")]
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

/// Renders a clip to `out`: `.mp4` (H.264 yuv420p + AAC of the music), `.gif`, or a folder of
/// PNG frames (any other path).
pub fn render_clip(clip: &Clip, music: Option<&Path>, out: &Path, settings: &RenderSettings) -> Result<RenderReport, RenderError> {
    let _ = (clip, music, settings);
    Err(RenderError::Output { path: out.to_owned(), message: "the renderer is being built".into() })
}

/// The actor for a synthesized dance (fingers and eyes hidden, feet found by name).
pub fn dance_actor<'a>(dance: &'a crate::synthesis::Dance, label: Option<String>) -> Actor<'a> {
    skeleton_actor(&dance.skeleton, &dance.positions, dance.frame_time_s, label)
}

/// An actor for positions of a skeleton.
pub fn skeleton_actor<'a>(skeleton: &crate::motion::skeleton::Skeleton, positions: &'a [Vec3], frame_time_s: f64, label: Option<String>) -> Actor<'a> {
    let hide = crate::motion::intensity::IntensitySettings::default();
    let hidden = skeleton.joints.iter().map(|j| hide.zero_weight_joints.iter().any(|p| crate::motion::manifest::glob_match(p, &j.name))).collect();
    let roles = crate::metrics::BodyRoles::find(skeleton, &crate::metrics::RoleNames::default());
    let feet = [roles.l_ankle, roles.r_ankle, roles.l_toe, roles.r_toe].into_iter().flatten().collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    Actor { positions, joints: skeleton.num_joints(), parents: skeleton.joints.iter().map(|j| j.parent).collect(), feet, hidden, frame_time_s, label }
}

/// The clip of a synthesized dance over its music (bars and beats for the counter).
pub fn dance_clip<'a>(dance: &'a crate::synthesis::Dance, music: &crate::music::MusicAnalysis, title: Option<String>) -> Clip<'a> {
    Clip {
        actors: vec![dance_actor(dance, None)],
        start_s: dance.start_s,
        duration_s: dance.frames as f64 * dance.frame_time_s,
        bars_s: music.bars.iter().map(|b| b.start_s).collect(),
        beats_s: music.beats_s.clone(),
        title,
    }
}
