//! Poses for drawing, in one place: a dancer's points per frame, in millimetres, with the renderer's own
//! figure (limbs, radii, feet, head, colour) from [`crate::render::scene::prepare`], so that the
//! browser's capsule body looks like the videos'. Poses, never pixels.

use serde::Serialize;

use crate::synthesis::Dance;
use crate::synthesis::assemble::DancePoints;

/// Frames per second of the poses sent to the page.
pub const PAGE_FPS: f64 = 30.0;

/// One dancer, resampled at [`PAGE_FPS`], the floor under its feet.
#[derive(Clone, Debug, Serialize)]
pub struct Poses {
    pub fps: f64,
    pub frames: usize,
    /// Music time of frame 0, seconds.
    pub start_s: f64,
    pub points: usize,
    /// Parent of each point (-1 for the root): the limbs drawn.
    pub parents: Vec<i64>,
    pub hidden: Vec<bool>,
    pub feet: Vec<bool>,
    /// Radius of the limb ending at each point, metres.
    pub radius: Vec<f32>,
    /// Radius of the sphere at each point, metres.
    pub joint_radius: Vec<f32>,
    pub head: Option<usize>,
    pub color: [f32; 3],
    /// `frames * points * 3` coordinates (x, y, z; Y up), millimetres.
    pub positions: Vec<i32>,
}

/// The poses of a dance.
pub fn of_dance(dance: &Dance) -> Poses {
    let actor = crate::render::dance_actor(dance, None);
    of_actor(&actor, dance.frames as f64 * dance.frame_time_s, dance.start_s)
}

/// The poses of a dance's points ([`crate::synthesis::assemble::assemble_points`]): what the
/// page draws, without channel values.
pub fn of_points(dance: &DancePoints) -> Poses {
    let actor = crate::render::points_actor(
        &dance.skeleton,
        &dance.positions[..],
        dance.parents.clone(),
        dance.frame_time_s,
        &dance.figure,
        None,
    );
    of_actor(&actor, dance.frames as f64 * dance.frame_time_s, dance.start_s)
}

fn of_actor(actor: &crate::render::Actor, duration_s: f64, start_s: f64) -> Poses {
    let frames = ((duration_s * PAGE_FPS).floor() as usize).max(1);
    let p = crate::render::scene::prepare(std::slice::from_ref(actor), PAGE_FPS, frames)
        .pop()
        .expect("one actor in, one out");
    Poses {
        fps: PAGE_FPS,
        frames,
        start_s,
        points: p.points,
        parents: p.parents.iter().map(|q| q.map_or(-1, |q| q as i64)).collect(),
        hidden: p.hidden,
        feet: p.feet,
        radius: p.radius,
        joint_radius: p.joint_radius,
        head: p.head,
        color: p.color,
        positions: millimetres(&p.positions),
    }
}

/// Coordinates in whole millimetres, x y z per point.
fn millimetres(points: &[glam::Vec3]) -> Vec<i32> {
    let mut out = Vec::with_capacity(points.len() * 3);
    for v in points {
        out.extend_from_slice(&[v.x, v.y, v.z].map(|c| (c * 1000.0).round() as i32));
    }
    out
}
