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
