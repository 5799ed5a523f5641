//! The motion database: BVH takes in, 4-count segments out (METHOD.md section 1).
//!
//! 1. [`bvh`]: read BVH (`.bvh`, `.bvh.gz`) through bvh_anim behind a validating pre-scan; write BVH.
//! 2. [`skeleton`]: joints, channels, rotation orders; forward kinematics to world positions.
//! 3. [`manifest`]: per-dataset and per-file facts (frame time, trim, scale, labels, partners).
//! 4. [`intensity`]: W(f), paper Eq. 2.
//! 5. [`beats`]: counts from the motion, with the music's beat tracker.
//! 6. [`database`]: everything together, segments of 4 counts, cached.

pub mod beats;
pub mod bvh;
pub mod database;
pub mod intensity;
pub mod manifest;
pub mod skeleton;

pub use database::{MotionDatabase, MotionSettings, Segment, Take};
