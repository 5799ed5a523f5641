//! From joint positions to what the GPU draws: the camera that keeps the dancers framed, limbs
//! as capsules, joints as spheres, blob shadows, foot-contact colours.

use glam::{Mat4, Vec3};

use super::gpu::{BodyInstance, CameraUniform, ShadowInstance, ViewDraw};
use super::{Actor, CameraMode};

/// Colours per actor (lead, follow, then a palette).
pub const ACTOR_COLORS: [[f32; 3]; 6] = [
    [0.22, 0.42, 0.72],
    [0.86, 0.42, 0.33],
    [0.30, 0.62, 0.40],
    [0.62, 0.40, 0.70],
    [0.80, 0.65, 0.25],
    [0.35, 0.60, 0.70],
];
const CONTACT_COLOR: [f32; 3] = [1.0, 0.78, 0.15];
const FOV_Y_DEG: f32 = 32.0;
/// Share of the frame the dancers may fill (the rest is margin).
const FILL: f32 = 0.9;

/// A camera path: per frame, eye and target.
#[derive(Clone, Debug)]
pub struct CameraPath {
    pub eyes: Vec<Vec3>,
    pub targets: Vec<Vec3>,
    pub aspect: f32,
}

/// Prepared geometry of one actor: positions shifted onto the floor, and per-point flags.
pub struct PreparedActor {
    pub points: usize,
    pub frames: usize,
    pub positions: Vec<Vec3>,
    pub parents: Vec<Option<usize>>,
    pub hidden: Vec<bool>,
    pub feet: Vec<bool>,
    /// Radius of the limb ending at each point.
    pub radius: Vec<f32>,
    /// Radius of the sphere at each point: covers every limb that meets there.
    pub joint_radius: Vec<f32>,
    pub color: [f32; 3],
    pub frame_time_s: f64,
    /// Which point is the head (drawn as a larger sphere).
    pub head: Option<usize>,
}

fn gaussian_smooth_vec(x: &[Vec3], sigma: f32) -> Vec<Vec3> {
    if sigma <= 0.0 || x.is_empty() {
        return x.to_vec();
    }
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-r..=r).map(|i| (-0.5 * (i as f32 / sigma).powi(2)).exp()).collect();
    let n = x.len() as i64;
    (0..n)
        .map(|i| {
            let mut s = Vec3::ZERO;
            let mut w = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let t = (i + j as i64 - r).clamp(0, n - 1) as usize;
                s += x[t] * *kv;
                w += kv;
            }
            s / w
        })
        .collect()
}

/// Resamples an actor's motion at `fps` over `frames` output frames (nearest source frame),
/// puts the floor under the feet, and decides what is drawn and how thick.
pub fn prepare(actors: &[Actor], fps: f64, frames: usize) -> Vec<PreparedActor> {
    // The floor: a low percentile of each frame's lowest point, over all actors.
    let mut lows: Vec<f32> = Vec::new();
    for a in actors {
        let n = a.positions.len() / a.joints.max(1);
        for f in 0..n {
            let p = &a.positions[f * a.joints..(f + 1) * a.joints];
            let low = p
                .iter()
                .enumerate()
                .filter(|(j, _)| !a.hidden.get(*j).copied().unwrap_or(false))
                .map(|(_, v)| v.y)
                .fold(f32::INFINITY, f32::min);
            if low.is_finite() {
                lows.push(low);
            }
        }
    }
    lows.sort_by(f32::total_cmp);
    let floor_y = lows.get(lows.len() / 50).copied().unwrap_or(0.0);
    actors
        .iter()
        .enumerate()
        .map(|(ai, a)| {
            let src_frames = a.positions.len() / a.joints.max(1);
            let mut positions = Vec::with_capacity(frames * a.joints);
            for f in 0..frames {
                let t = f as f64 / fps;
                let s = ((t / a.frame_time_s).round() as usize).min(src_frames.saturating_sub(1));
                positions.extend(
                    a.positions[s * a.joints..(s + 1) * a.joints].iter().map(|p| *p - Vec3::new(0.0, floor_y, 0.0)),
                );
            }
            // Limb thickness from the rest lengths: a tenth of the median limb, clamped.
            let mut radius = vec![0.04f32; a.joints];
            let mut head = None;
            for j in 0..a.joints {
                if let Some(p) = a.parents[j] {
                    let len = (a.positions[j] - a.positions[p]).length();
                    radius[j] = (0.22 * len).clamp(0.028, 0.065);
                }
            }
            for (j, r) in radius.iter_mut().enumerate() {
                if a.parents[j].is_none() {
                    *r = 0.07;
                }
            }
            // The head: the non-hidden point highest above the root in the first frame, among
            // those with no visible children.
            let has_child: Vec<bool> =
                (0..a.joints).map(|j| (0..a.joints).any(|c| a.parents[c] == Some(j) && !a.hidden[c])).collect();
            let mut best = f32::NEG_INFINITY;
            for j in 0..a.joints {
                if !a.hidden[j] && a.parents[j].is_some() && !has_child[j] {
                    let h = a.positions[j].y - a.positions[0].y;
                    if h > best {
                        best = h;
                        head = Some(j);
                    }
                }
            }
            let mut joint_radius = radius.clone();
            for j in 0..a.joints {
                if let Some(p) = a.parents[j] {
                    if !a.hidden[j] {
                        joint_radius[p] = joint_radius[p].max(radius[j]);
                    }
                }
            }
            for r in joint_radius.iter_mut() {
                *r *= 1.06;
            }
            let mut feet = vec![false; a.joints];
            for &f in &a.feet {
                if f < a.joints {
                    feet[f] = true;
                }
            }
            // End sites below a foot joint are feet too (the toes).
            for j in 0..a.joints {
                if let Some(p) = a.parents[j] {
                    if feet[p] && !has_child[j] {
                        feet[j] = true;
                    }
                }
            }
            PreparedActor {
                points: a.joints,
                frames,
                positions,
                parents: a.parents.clone(),
                hidden: a.hidden.clone(),
                feet,
                radius,
                joint_radius,
                color: ACTOR_COLORS[ai % ACTOR_COLORS.len()],
                frame_time_s: 1.0 / fps,
                head,
            }
        })
        .collect()
}

/// A camera for the whole clip. Azimuth faces the dancers' mean facing (seen three-quarters
/// from the front); elevation 14 degrees. `Follow` tracks the smoothed centre; `Fixed` looks at
/// the centre of everything. The distance is the smallest that keeps every visible point inside
/// the frame (with a margin) on every frame, and at least 2.2 m.
pub fn camera_path(actors: &[PreparedActor], aspect: f32, mode: CameraMode) -> CameraPath {
    let frames = actors.first().map(|a| a.frames).unwrap_or(0);
    fn visible(a: &PreparedActor, f: usize) -> impl Iterator<Item = Vec3> + '_ {
        (0..a.points).filter(move |&j| !a.hidden[j]).map(move |j| a.positions[f * a.points + j])
    }
    let centres: Vec<Vec3> = (0..frames)
        .map(|f| {
            let mut s = Vec3::ZERO;
            let mut n = 0.0;
            for a in actors {
                for p in visible(a, f) {
                    s += p;
                    n += 1.0;
                }
            }
            if n > 0.0 { s / n } else { Vec3::ZERO }
        })
        .collect();
    let targets: Vec<Vec3> = match mode {
        CameraMode::Follow => gaussian_smooth_vec(&centres, 0.6 * (1.0 / actors[0].frame_time_s as f32)),
        CameraMode::Fixed => {
            let mut lo = Vec3::splat(f32::INFINITY);
            let mut hi = Vec3::splat(f32::NEG_INFINITY);
            for c in &centres {
                lo = lo.min(*c);
                hi = hi.max(*c);
            }
            vec![(lo + hi) * 0.5; frames]
        }
    };
    // Seen from the front, turned a little (three-quarter view).
    let forward = mean_forward(&actors[0]);
    let azimuth = forward.z.atan2(forward.x) + 0.45;
    let elev = 14f32.to_radians();
    let dir = Vec3::new(azimuth.cos() * elev.cos(), elev.sin(), azimuth.sin() * elev.cos());
    let up = Vec3::Y;
    let right = up.cross(dir).normalize();
    let cam_up = dir.cross(right).normalize();
    let tan_v = (FOV_Y_DEG.to_radians() * 0.5).tan() * FILL;
    let tan_h = tan_v * aspect;
    let mut dist = 2.2f32;
    for f in 0..frames {
        let t = targets[f];
        for a in actors {
            for p in visible(a, f) {
                for q in [p, Vec3::new(p.x, 0.0, p.z)] {
                    let o = q - t;
                    let need = o.dot(dir) + (o.dot(right).abs() / tan_h).max(o.dot(cam_up).abs() / tan_v);
                    dist = dist.max(need + 0.05);
                }
            }
        }
    }
    let eyes = targets.iter().map(|t| *t + dir * dist).collect();
    CameraPath { eyes, targets, aspect }
}

/// The first actor's mean forward direction (horizontal), from the cross product of the up axis
/// and the vector between the two feet-side hips when they can be found, else +Z.
fn mean_forward(a: &PreparedActor) -> Vec3 {
    // Children of the root: the two farthest apart sideways are the hips.
    let kids: Vec<usize> = (0..a.points).filter(|&j| a.parents[j] == Some(0) && !a.hidden[j]).collect();
    let mut best = None;
    let mut far = 0.0;
    for (i, &x) in kids.iter().enumerate() {
        for &y in &kids[i + 1..] {
            let d = a.positions[x] - a.positions[y];
            let h = (d.x * d.x + d.z * d.z).sqrt();
            if h > far {
                far = h;
                best = Some((x, y));
            }
        }
    }
    let Some((l, r)) = best else { return Vec3::Z };
    let mut sum = Vec3::ZERO;
    for f in 0..a.frames {
        let side = a.positions[f * a.points + l] - a.positions[f * a.points + r];
        let fwd = Vec3::new(side.x, 0.0, side.z).cross(Vec3::Y);
        sum += fwd.normalize_or_zero();
    }
    // The sign is arbitrary (which hip is left): pick the side the head leans towards? Keep a
    // consistent choice: the direction the toes point, if known.
    let toe_dir = {
        let mut s = Vec3::ZERO;
        for j in 0..a.points {
            if a.feet[j] && a.parents[j].is_some_and(|p| a.feet[p]) {
                let p = a.parents[j].unwrap_or(0);
                for f in (0..a.frames).step_by(10) {
                    let d = a.positions[f * a.points + j] - a.positions[f * a.points + p];
                    s += Vec3::new(d.x, 0.0, d.z);
                }
            }
        }
        s
    };
    let fwd = sum.normalize_or_zero();
    if toe_dir.length() > 0.0 && fwd.dot(toe_dir) < 0.0 {
        -fwd
    } else if fwd.length() > 0.0 {
        fwd
    } else {
        Vec3::Z
    }
}

/// sRGB to linear light.
pub fn linear(c: [f32; 3]) -> [f32; 3] {
    c.map(|v| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) })
}

fn linear4(c: [f32; 3]) -> [f32; 4] {
    let l = linear(c);
    [l[0], l[1], l[2], 1.0]
}

/// The camera uniform of frame `f`.
pub fn camera_uniform(path: &CameraPath, f: usize) -> CameraUniform {
    let eye = path.eyes[f.min(path.eyes.len() - 1)];
    let target = path.targets[f.min(path.targets.len() - 1)];
    let view = Mat4::look_at_rh(eye, target, Vec3::Y);
    let proj = Mat4::perspective_rh(FOV_Y_DEG.to_radians(), path.aspect, 0.05, 200.0);
    let vp = proj * view;
    let fog = (eye - target).length() * 4.0 + 6.0;
    // The horizon: where a far point level with the eye lands on screen.
    let fwd = Vec3::new(target.x - eye.x, 0.0, target.z - eye.z).normalize_or_zero();
    let far = vp * (eye + fwd * 1.0e4).extend(1.0);
    let horizon = if far.w > 0.0 { far.y / far.w } else { -1.0 };
    CameraUniform {
        view_proj: vp.to_cols_array_2d(),
        eye: [eye.x, eye.y, eye.z, 1.0],
        light: [-0.35, -0.85, -0.40, fog],
        sky_top: linear4([0.55, 0.63, 0.75]),
        sky_horizon: linear4([0.86, 0.86, 0.85]),
        floor: [0.5, (eye - target).length() * 1.6 + 2.0, (eye - target).length() * 3.5 + 6.0, horizon],
    }
}

/// Model matrix of a cylinder from `a` to `b` with radius `r` (unit cylinder along +Y).
fn cylinder_matrix(a: Vec3, b: Vec3, r: f32) -> Option<[[f32; 4]; 4]> {
    let axis = b - a;
    let len = axis.length();
    if len < 1e-5 {
        return None;
    }
    let y = axis / len;
    let helper = if y.x.abs() < 0.9 { Vec3::X } else { Vec3::Z };
    let x = y.cross(helper).normalize();
    let z = x.cross(y);
    Some([
        [x.x * r, x.y * r, x.z * r, 0.0],
        [axis.x, axis.y, axis.z, 0.0],
        [z.x * r, z.y * r, z.z * r, 0.0],
        [a.x, a.y, a.z, 1.0],
    ])
}

fn sphere_matrix(c: Vec3, r: f32) -> [[f32; 4]; 4] {
    [[r, 0.0, 0.0, 0.0], [0.0, r, 0.0, 0.0], [0.0, 0.0, r, 0.0], [c.x, c.y, c.z, 1.0]]
}

/// Whether a foot point is on the floor at frame `f`: low and slow.
pub fn in_contact(a: &PreparedActor, f: usize, j: usize) -> bool {
    let p = a.positions[f * a.points + j];
    if p.y > 0.06 {
        return false;
    }
    let f0 = f.saturating_sub(1);
    let f1 = (f + 1).min(a.frames - 1);
    if f1 == f0 {
        return true;
    }
    let d = a.positions[f1 * a.points + j] - a.positions[f0 * a.points + j];
    let v = (d.x * d.x + d.z * d.z).sqrt() / ((f1 - f0) as f64 * a.frame_time_s) as f32;
    v < 0.5
}

/// The instances of one view at frame `f`.
pub fn build_view(
    actors: &[PreparedActor],
    path: &CameraPath,
    f: usize,
    viewport: [u32; 4],
    foot_contact: bool,
) -> ViewDraw {
    let mut v = ViewDraw { viewport, camera: Some(camera_uniform(path, f)), ..Default::default() };
    for a in actors {
        let base = f * a.points;
        let joint_color = |j: usize| {
            let c = if foot_contact && a.feet[j] && in_contact(a, f, j) {
                CONTACT_COLOR
            } else {
                [a.color[0] * 1.12 + 0.04, a.color[1] * 1.12 + 0.04, a.color[2] * 1.12 + 0.04]
            };
            linear4([c[0].min(1.0), c[1].min(1.0), c[2].min(1.0)])
        };
        let limb = linear4(a.color);
        for j in 0..a.points {
            if a.hidden[j] {
                continue;
            }
            let p = a.positions[base + j];
            if let Some(parent) = a.parents[j] {
                if !a.hidden[parent] {
                    let q = a.positions[base + parent];
                    let r = a.radius[j];
                    if let Some(m) = cylinder_matrix(q, p, r) {
                        v.cylinders.push(BodyInstance { m, color: limb });
                    }
                    let h = 0.5 * (p.y + q.y).max(0.0);
                    v.shadows.push(ShadowInstance {
                        ends: [q.x, q.z, p.x, p.z],
                        params: [r * 1.6 + 0.02, 0.42 * (-h / 0.9).exp(), 0.04 + 0.18 * h, 0.0],
                    });
                }
            }
            let r = if Some(j) == a.head { 0.105 } else { a.joint_radius[j] };
            let c = if Some(j) == a.head {
                // The head sits above the last neck point.
                let par = a.parents[j].map(|pj| a.positions[base + pj]).unwrap_or(p);
                p + (p - par).normalize_or_zero() * 0.02
            } else {
                p
            };
            v.spheres.push(BodyInstance { m: sphere_matrix(c, r), color: joint_color(j) });
            if Some(j) == a.head {
                v.shadows.push(ShadowInstance {
                    ends: [c.x, c.z, c.x, c.z],
                    params: [0.16, 0.3 * (-c.y / 0.9).exp(), 0.1 + 0.15 * c.y, 0.0],
                });
            }
        }
    }
    v
}

/// Projects a world point to pixel coordinates of a view (for tests and labels).
pub fn project(path: &CameraPath, f: usize, p: Vec3, viewport: [u32; 4]) -> Option<(f32, f32)> {
    let c = camera_uniform(path, f);
    let m = Mat4::from_cols_array_2d(&c.view_proj);
    let h = m * p.extend(1.0);
    if h.w <= 0.0 {
        return None;
    }
    let ndc = h.truncate() / h.w;
    let x = viewport[0] as f32 + (ndc.x * 0.5 + 0.5) * viewport[2] as f32;
    let y = viewport[1] as f32 + (1.0 - (ndc.y * 0.5 + 0.5)) * viewport[3] as f32;
    Some((x, y))
}
