//! The motion database: BVH takes in, 4-count segments out (METHOD.md section 1).
//!
//! 1. [`bvh`]: read BVH (`.bvh`, `.bvh.gz`) through bvh_anim behind a validating pre-scan; write BVH.
//! 2. [`skeleton`]: joints, channels, rotation orders; forward kinematics to world positions.
//! 3. [`manifest`]: per-dataset and per-file facts (frame time, trim, scale, labels, partners).
//! 4. [`intensity`]: W(f), paper Eq. 2.
//! 5. [`beats`]: counts from the motion, with the music's beat tracker.
//! 6. [`joint_map`]: which joint plays each named body part (set by a manifest, kept in the
//!    database; the measures and the renderer read it).
//! 7. [`database`]: everything together, segments of 4 counts, cached.
//! 8. [`mirror`]: a motion mirrored left-right through the joint map.

pub mod beats;
pub mod bvh;
pub mod database;
pub mod intensity;
pub mod joint_map;
pub mod manifest;
pub mod mirror;
pub mod quality;
pub mod skeleton;

pub use database::{MotionDatabase, MotionSettings, Segment, Take};
pub use joint_map::{Figure, JointMap};

/// The frame times a motion may have, seconds: 1000 to 2 frames a second. Outside it the
/// number is a mistake in the file or the settings (a 1e9 s frame time once asked for a
/// 15-petabyte frame buffer), and every size derived from it would be absurd.
pub const FRAME_TIME_RANGE_S: (f64, f64) = (1e-3, 0.5);

/// Why a motion (a take, its beats, its body parts) cannot be used; each names its file where
/// there is one.
#[derive(Clone, Debug, thiserror::Error)]
pub enum MotionError {
    #[error("{}: frame time {frame_time_s} s ({origin}) lies outside the plausible range {}-{} s (1000 to 2 \
        frames a second); if it is wrong, set frame_time_s for this file in the dataset manifest (or \
        --frame-time)", path.display(), FRAME_TIME_RANGE_S.0, FRAME_TIME_RANGE_S.1)]
    FrameTime { path: std::path::PathBuf, frame_time_s: f64, origin: String },
    /// Parts of the joint map the skeleton has none of (each with the names tried).
    #[error("the joint map names no joint of this skeleton for: {}; set them under [joint_map] (joint names, or \
        NAME.end for an end site)", missing.join("; "))]
    JointMap { missing: Vec<String> },
    /// The beats of a take cannot be found or are unusable.
    #[error("{0}")]
    Beats(String),
    /// A file (a take, a beats sidecar) that cannot be used as it is.
    #[error("{}: {message}", path.display())]
    File { path: std::path::PathBuf, message: String },
    /// A line of a text file (a beats sidecar), 1-based.
    #[error("{}:{line}: {message}", path.display())]
    FileLine { path: std::path::PathBuf, line: usize, message: String },
    #[error(transparent)]
    Bvh(#[from] std::sync::Arc<bvh::BvhError>),
}

impl From<bvh::BvhError> for MotionError {
    fn from(e: bvh::BvhError) -> Self {
        MotionError::Bvh(std::sync::Arc::new(e))
    }
}

/// Checks a frame time against [`FRAME_TIME_RANGE_S`]; `origin` says where it came from (the
/// file, a manifest override, an option), for the message.
pub fn check_frame_time(path: &std::path::Path, frame_time_s: f64, origin: &str) -> Result<(), MotionError> {
    let (lo, hi) = FRAME_TIME_RANGE_S;
    if frame_time_s.is_finite() && (lo..=hi).contains(&frame_time_s) {
        return Ok(());
    }
    Err(MotionError::FrameTime { path: path.to_owned(), frame_time_s, origin: origin.to_string() })
}
