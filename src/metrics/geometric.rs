//! Geometric (relational) features of Mueller, Roeder & Clausen (2005) as AIST++ and Bailando
//! compute them: 32 boolean relations between body parts per frame, averaged over a clip. The
//! lowest point of a frame (`y_min`) is the lowest of the 19 parts (SMPL's 24 joints there).
//! Thresholds are multiples of the body's own humerus length, shoulder width and hip width
//! (the public code uses fixed SMPL values); velocities use the motion's real frame time (the
//! public code assumes 1/120 s whatever the data: `upstream_quirk` reproduces that). Everything
//! else follows the public code, its argument order included (see relations 5 and 6).

use glam::Vec3;

use super::joints::Body;

/// Number of geometric features.
pub const GEOMETRIC_DIM: usize = 32;

/// The body's own lengths the thresholds scale with, metres: humerus (shoulder to elbow),
/// shoulder width, hip width; medians over frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyScale {
    pub humerus: f32,
    pub shoulder_width: f32,
    pub hip_width: f32,
}

impl BodyScale {
    pub fn of(body: &Body) -> BodyScale {
        let p = &body.parts;
        let step = (body.frames / 200).max(1);
        let median = |a: usize, b: usize| {
            let v: Vec<f64> =
                (0..body.frames).step_by(step).map(|f| (body.at(f, a) - body.at(f, b)).length() as f64).collect();
            crate::util::median(&v).unwrap_or(0.0) as f32
        };
        BodyScale {
            humerus: median(p.l_shoulder, p.l_elbow),
            shoulder_width: median(p.l_shoulder, p.r_shoulder),
            hip_width: median(p.l_hip, p.r_hip),
        }
    }
}

/// `p` lies more than `th` in front of the plane through `a`, `b`, `c` (normal (c-a) x (b-a)).
fn plane(a: Vec3, b: Vec3, c: Vec3, p: Vec3, th: f32) -> bool {
    let n = (c - a).cross(b - a);
    n.dot(p - a) / n.length() > th
}

/// `p` lies more than `th` past the plane through `a` with normal `n2 - n1`.
fn nplane(n1: Vec3, n2: Vec3, a: Vec3, p: Vec3, th: f32) -> bool {
    let n = n2 - n1;
    n.dot(p - a) / n.length() > th
}

/// The angle between `j2 - j1` and `k2 - k1` lies strictly inside `(lo, hi)` degrees.
fn angle(j1: Vec3, j2: Vec3, k1: Vec3, k2: Vec3, lo: f32, hi: f32) -> bool {
    let (j, k) = (j2 - j1, k2 - k1);
    let deg = (j.dot(k) / (j.length() * k.length())).acos().to_degrees();
    deg > lo && deg < hi
}

/// Per-frame relations, each frame against the one before.
struct Frame<'a> {
    body: &'a Body,
    f: usize,
    dt: f32,
    y_min: f32,
}

impl Frame<'_> {
    fn now(&self, p: usize) -> Vec3 {
        self.body.at(self.f, p)
    }
    fn prev(&self, p: usize) -> Vec3 {
        self.body.at(self.f - 1, p)
    }
    /// Speed of `p` relative to `j1` along the direction `j2 - j1` exceeds `th` (m/s).
    fn moves(&self, j1: usize, j2: usize, p: usize, th: f32) -> bool {
        let v = (self.now(p) - self.now(j1)) - (self.prev(p) - self.prev(j1));
        let d = self.now(j2) - self.now(j1);
        v.dot(d) / d.length() / self.dt > th
    }
    /// Speed of `p` relative to `j1` along the normal of the plane `j1`, `j2`, `j3` exceeds `th`.
    fn nmoves(&self, j1: usize, j2: usize, j3: usize, p: usize, th: f32) -> bool {
        let v = (self.now(p) - self.now(j1)) - (self.prev(p) - self.prev(j1));
        let d = (self.now(j3) - self.now(j1)).cross(self.now(j2) - self.now(j1));
        v.dot(d) / d.length() / self.dt > th
    }
    fn fast(&self, p: usize, th: f32) -> bool {
        (self.now(p) - self.prev(p)).length() / self.dt > th
    }
}

/// The 32 relations, averaged over frames 1.. of a body (None for fewer than 2 frames).
pub fn geometric_features(body: &Body, scale: &BodyScale, upstream_quirk: bool) -> Option<Vec<f32>> {
    if body.frames < 2 {
        return None;
    }
    let dt = if upstream_quirk { 1.0 / 120.0 } else { body.frame_time_s as f32 };
    let (hl, sw, hw) = (scale.humerus, scale.shoulder_width, scale.hip_width);
    let p = &body.parts;
    let (zero, y_unit) = (Vec3::ZERO, Vec3::Y);
    let mut acc = [0u32; GEOMETRIC_DIM];
    for f in 1..body.frames {
        let row = &body.points[f * body.stride..(f + 1) * body.stride];
        let y_min = row.iter().map(|v| v.y).fold(f32::INFINITY, f32::min);
        let fr = Frame { body, f, dt, y_min };
        let x = |i: usize| fr.now(i);
        let ymin = Vec3::new(0.0, fr.y_min, 0.0);
        let rel: [bool; GEOMETRIC_DIM] = [
            fr.nmoves(p.neck, p.r_hip, p.l_hip, p.r_wrist, 1.8 * hl),
            fr.nmoves(p.neck, p.l_hip, p.r_hip, p.l_wrist, 1.8 * hl),
            nplane(x(p.chest), x(p.neck), x(p.neck), x(p.r_wrist), 0.2 * hl),
            nplane(x(p.chest), x(p.neck), x(p.neck), x(p.l_wrist), 0.2 * hl),
            // The public code's `f_move(j1, j2, j3, j4)` measures j3 and never reads j4, so its
            // "right hand" and "left hand" versions of this relation are the same: kept as is.
            fr.moves(p.belly, p.chest, p.chest, 1.8 * hl),
            fr.moves(p.belly, p.chest, p.chest, 1.8 * hl),
            angle(x(p.r_elbow), x(p.r_shoulder), x(p.r_elbow), x(p.r_wrist), 0.0, 110.0),
            angle(x(p.l_elbow), x(p.l_shoulder), x(p.l_elbow), x(p.l_wrist), 0.0, 110.0),
            nplane(x(p.l_shoulder), x(p.r_shoulder), x(p.l_wrist), x(p.r_wrist), 2.5 * sw),
            fr.moves(p.l_wrist, p.r_wrist, p.r_wrist, 1.4 * hl),
            fr.moves(p.r_wrist, p.root, p.l_wrist, 1.4 * hl),
            fr.moves(p.l_wrist, p.root, p.r_wrist, 1.4 * hl),
            fr.fast(p.r_wrist, 2.5 * hl),
            fr.fast(p.l_wrist, 2.5 * hl),
            plane(x(p.root), x(p.l_hip), x(p.l_toe), x(p.r_ankle), 0.38 * hl),
            plane(x(p.root), x(p.r_hip), x(p.r_toe), x(p.l_ankle), 0.38 * hl),
            nplane(zero, y_unit, ymin, x(p.r_ankle), 1.2 * hl),
            nplane(zero, y_unit, ymin, x(p.l_ankle), 1.2 * hl),
            nplane(x(p.l_hip), x(p.r_hip), x(p.l_ankle), x(p.r_ankle), 2.1 * hw),
            angle(x(p.r_knee), x(p.r_hip), x(p.r_knee), x(p.r_ankle), 0.0, 110.0),
            angle(x(p.l_knee), x(p.l_hip), x(p.l_knee), x(p.l_ankle), 0.0, 110.0),
            fr.fast(p.r_ankle, 2.5 * hl),
            fr.fast(p.l_ankle, 2.5 * hl),
            angle(x(p.neck), x(p.root), x(p.r_shoulder), x(p.r_elbow), 25.0, 180.0),
            angle(x(p.neck), x(p.root), x(p.l_shoulder), x(p.l_elbow), 25.0, 180.0),
            angle(x(p.neck), x(p.root), x(p.r_hip), x(p.r_knee), 50.0, 180.0),
            angle(x(p.neck), x(p.root), x(p.l_hip), x(p.l_knee), 50.0, 180.0),
            plane(x(p.r_ankle), x(p.neck), x(p.l_ankle), x(p.root), 0.5 * hl),
            angle(x(p.neck), x(p.root), zero, y_unit, 70.0, 110.0),
            nplane(zero, -y_unit, ymin, x(p.r_wrist), -1.2 * hl),
            nplane(zero, -y_unit, ymin, x(p.l_wrist), -1.2 * hl),
            fr.fast(p.root, 2.3 * hl),
        ];
        for (a, &b) in acc.iter_mut().zip(rel.iter()) {
            *a += b as u32;
        }
    }
    let n = (body.frames - 1) as f32;
    Some(acc.iter().map(|&v| v as f32 / n).collect())
}
