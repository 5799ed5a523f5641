//! # choreo: choreographic authoring of character dance animation
//!
//! A research harness for the system of Kakitsuka et al., "A choreographic authoring system for
//! character dance animation reflecting a user's preference". A choreographer (or a simulated
//! one) builds a dance to a piece of music from a database of real dances cut every 4 counts.
//!
//! The pipeline, stage by stage (one module each):
//!
//! 1. **Motion** ([`motion`]): BVH takes are read, forward kinematics gives joint positions,
//!    the counts are found from the motion, and takes are cut into 4-count segments.
//! 2. **Music** ([`music`]): a track is decoded, its beats tracked and grouped into bars, and
//!    each bar's mean RMS computed. Music and motion share one beat tracker ([`rhythm`]).
//! 3. **Features** ([`features`]): per segment, intensity and eigen features (D and Sim); per
//!    pair, the connectivity S_seg; per bar and segment, the music fit rel.
//! 4. **Search** ([`search`]): for one bar, rounds of 6 diverse candidates (paper Eq. 1 and 3)
//!    refined by relevance feedback from a (simulated) user.
//! 5. **Session** ([`session`]): one person's (or simulated user's) authoring of one dance to
//!    one song: each bar's rounds, the fixed segments, the plan, undo and redo, one
//!    `step(action)` for every change, and its log (JSON lines) with the replay. The server
//!    ([`serve`]) and the experiment's users both work through it.
//! 6. **Synthesis** ([`synthesis`]): every bar gets a segment; fixed bars keep theirs; the rest
//!    minimise the sum of 1/S_seg (Dijkstra); segments are time-warped onto the beats and
//!    blended.
//! 7. **Render** ([`render`]): headless wgpu frames, MP4 with the music, GIF, PNG, the
//!    candidate grid.
//! 8. **Metrics** ([`metrics`]): beat alignment, foot contact, skating, FID/diversity.
//! 9. **Experiment** ([`experiment`]) and **Report** ([`report`]): config-driven sweeps of
//!    simulated users, tables, figures and regression checks; `choreo serve` ([`serve`]) is
//!    the page a person authors on.
//!
//! Ids that are not interchangeable are types ([`ids`]: a segment, a bar, a take).

pub mod cli;
pub mod config;
pub mod experiment;
pub mod features;
pub mod ids;
pub mod metrics;
pub mod motion;
pub mod music;
pub mod render;
pub mod report;
pub mod rhythm;
pub mod search;
pub mod serve;
pub mod session;
pub mod synthesis;
pub mod util;
