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
    /// The side of the body of each point: -1 left arm and leg, 1 right, 0 the rest
    /// ([`crate::motion::joint_map::point_sides`]), for telling left from right.
    pub side: Vec<i8>,
    /// `frames * points * 3` coordinates (x, y, z; Y up), millimetres.
    pub positions: Vec<i32>,
}

/// The poses of a dance.
pub fn of_dance(dance: &Dance) -> Poses {
    let actor = crate::render::dance_actor(dance, None);
    let parents = crate::motion::skeleton::point_parents(&dance.skeleton);
    let side = crate::motion::joint_map::point_sides(&dance.skeleton, &parents, &dance.figure.joint_map);
    of_actor(&actor, dance.frames as f64 * dance.frame_time_s, dance.start_s, side)
}

/// The poses of a couple's points (leader, follower), each in its own colour, as the videos
/// draw them.
pub fn of_couple(lead: &DancePoints, follow: &DancePoints) -> Vec<Poses> {
    let mut f = of_points(follow);
    f.color = crate::render::scene::ACTOR_COLORS[1];
    vec![of_points(lead), f]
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
    let side = crate::motion::joint_map::point_sides(&dance.skeleton, &dance.parents, &dance.figure.joint_map);
    of_actor(&actor, dance.frames as f64 * dance.frame_time_s, dance.start_s, side)
}

fn of_actor(actor: &crate::render::Actor, duration_s: f64, start_s: f64, mut side: Vec<i8>) -> Poses {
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
        side: {
            side.resize(p.points, 0);
            side
        },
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

/// The page's binary payload of one dancer or more (a couple), "CHPO" version 1, little-endian:
///
/// 1. `CHPO`, then the version (u32) and the header's length in bytes (u32);
/// 2. the header: JSON, `{"dancers": [...]}`, each dancer its figure (as [`Poses`], without
///    `positions`) and `visible`, the points drawn; padded with spaces to a multiple of 4 bytes;
/// 3. per dancer, in order: its root (point 0) per frame, `frames * 3` f32 metres; then each
///    visible point per frame relative to that frame's root, `frames * visible * 3` i16
///    millimetres (a point further than 32.767 m from its root is clamped: no body is that
///    large); padded to a multiple of 4 bytes.
///
/// Hidden points (fingers, eyes) are not sent: the page never draws them. The same poses as
/// the JSON to the millimetre, in about a seventh of the bytes.
pub fn encode(dancers: &[Poses]) -> Vec<u8> {
    #[derive(Serialize)]
    struct Head<'a> {
        fps: f64,
        frames: usize,
        start_s: f64,
        points: usize,
        parents: &'a [i64],
        hidden: &'a [bool],
        feet: &'a [bool],
        radius: &'a [f32],
        joint_radius: &'a [f32],
        head: Option<usize>,
        color: [f32; 3],
        side: &'a [i8],
        visible: Vec<usize>,
    }
    #[derive(Serialize)]
    struct Header<'a> {
        dancers: Vec<Head<'a>>,
    }
    let visible = |p: &Poses| (0..p.points).filter(|&j| !p.hidden.get(j).copied().unwrap_or(false)).collect();
    let header = Header {
        dancers: dancers
            .iter()
            .map(|p| Head {
                fps: p.fps,
                frames: p.frames,
                start_s: p.start_s,
                points: p.points,
                parents: &p.parents,
                hidden: &p.hidden,
                feet: &p.feet,
                radius: &p.radius,
                joint_radius: &p.joint_radius,
                head: p.head,
                color: p.color,
                side: &p.side,
                visible: visible(p),
            })
            .collect(),
    };
    let mut json = serde_json::to_vec(&header).expect("the header is plain data");
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(12 + json.len());
    out.extend_from_slice(b"CHPO");
    out.extend_from_slice(&1u32.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&json);
    for (p, h) in dancers.iter().zip(&header.dancers) {
        let at = |f: usize, j: usize, c: usize| p.positions.get((f * p.points + j) * 3 + c).copied().unwrap_or(0);
        for f in 0..p.frames {
            for c in 0..3 {
                out.extend_from_slice(&(at(f, 0, c) as f32 / 1000.0).to_le_bytes());
            }
        }
        for f in 0..p.frames {
            for &j in &h.visible {
                for c in 0..3 {
                    let d = (at(f, j, c) - at(f, 0, c)).clamp(i16::MIN as i32, i16::MAX as i32) as i16;
                    out.extend_from_slice(&d.to_le_bytes());
                }
            }
        }
        while out.len() % 4 != 0 {
            out.push(0);
        }
    }
    out
}

/// Reads [`encode`]'s payload back: each dancer's figure and its visible points per frame
/// (millimetres; hidden points are 0). For tests and tools; the page has its own reader.
pub fn decode(bytes: &[u8]) -> Result<Vec<Poses>, String> {
    #[derive(serde::Deserialize)]
    struct Head {
        fps: f64,
        frames: usize,
        start_s: f64,
        points: usize,
        parents: Vec<i64>,
        hidden: Vec<bool>,
        feet: Vec<bool>,
        radius: Vec<f32>,
        joint_radius: Vec<f32>,
        head: Option<usize>,
        color: [f32; 3],
        side: Vec<i8>,
        visible: Vec<usize>,
    }
    #[derive(serde::Deserialize)]
    struct Header {
        dancers: Vec<Head>,
    }
    let word = |at: usize| -> Result<u32, String> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| format!("the payload ends at byte {}", bytes.len()))
    };
    if bytes.get(..4) != Some(b"CHPO") || word(4)? != 1 {
        return Err("not a CHPO version 1 payload".into());
    }
    let n = word(8)? as usize;
    let json = bytes.get(12..12 + n).ok_or("the header runs past the payload")?;
    let header: Header = serde_json::from_slice(json).map_err(|e| format!("the header: {e}"))?;
    let mut at = 12 + n;
    let mut out = Vec::new();
    for h in header.dancers {
        if h.visible.iter().any(|&j| j >= h.points) {
            return Err("a visible point past the figure's points".into());
        }
        let roots = h.frames.checked_mul(12).ok_or("too many frames")?;
        let offsets = h.frames.checked_mul(h.visible.len() * 6).ok_or("too many frames")?;
        let body = bytes.get(at..at + roots + offsets).ok_or("the poses run past the payload")?;
        let mut positions = vec![0i32; h.frames * h.points * 3];
        for f in 0..h.frames {
            let mut root = [0i32; 3];
            for (c, r) in root.iter_mut().enumerate() {
                let k = (f * 3 + c) * 4;
                let m = f32::from_le_bytes([body[k], body[k + 1], body[k + 2], body[k + 3]]);
                *r = (m * 1000.0).round() as i32;
            }
            for (v, &j) in h.visible.iter().enumerate() {
                for c in 0..3 {
                    let k = roots + ((f * h.visible.len() + v) * 3 + c) * 2;
                    positions[(f * h.points + j) * 3 + c] = root[c] + i16::from_le_bytes([body[k], body[k + 1]]) as i32;
                }
            }
        }
        at += (roots + offsets).div_ceil(4) * 4;
        out.push(Poses {
            fps: h.fps,
            frames: h.frames,
            start_s: h.start_s,
            points: h.points,
            parents: h.parents,
            hidden: h.hidden,
            feet: h.feet,
            radius: h.radius,
            joint_radius: h.joint_radius,
            head: h.head,
            color: h.color,
            side: h.side,
            positions,
        });
    }
    Ok(out)
}
