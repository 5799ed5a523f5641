//! The skeleton of a BVH take, local poses, and forward kinematics to world joint positions.
//!
//! Conventions (the BVH ones, as Blender and MotionBuilder read them):
//! - A joint's local rotation is the product of its rotation channels *in the order listed*:
//!   `CHANNELS 3 Zrotation Xrotation Yrotation` means `R = Rz * Rx * Ry` acting on column vectors.
//! - A joint's local translation is its `OFFSET` plus its position channels (if it has any).
//! - `world(j) = world(parent) * T(translation_j) * R_j`.
//!
//! Positions come out in metres: file units times the dataset's unit scale, turned so that Y is up.

use glam::{DQuat, DVec3, Vec3};
use serde::{Deserialize, Serialize};

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn unit(self) -> DVec3 {
        match self {
            Axis::X => DVec3::X,
            Axis::Y => DVec3::Y,
            Axis::Z => DVec3::Z,
        }
    }
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }
}

/// One degree of freedom of a joint, as a BVH `CHANNELS` entry names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Channel {
    /// `Xposition` etc., in file units.
    Position(Axis),
    /// `Xrotation` etc., in degrees.
    Rotation(Axis),
}

impl Channel {
    /// The BVH spelling (`Zrotation`, `Xposition`).
    pub fn bvh_name(self) -> String {
        match self {
            Channel::Position(a) => format!("{}position", a.letter()),
            Channel::Rotation(a) => format!("{}rotation", a.letter()),
        }
    }
}

/// One joint of the hierarchy. Joints are stored parents-first (depth-first file order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    pub name: String,
    pub parent: Option<usize>,
    /// Offset from the parent joint, in file units.
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame's channel values.
    pub first_channel: usize,
    /// The `End Site` offset, if the joint has one (file units).
    pub end_site: Option<[f64; 3]>,
}

/// Which world axis is up in the source file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    #[default]
    Y,
    Z,
}

impl UpAxis {
    /// The rotation that turns this up axis into +Y.
    pub fn to_y_up(self) -> DQuat {
        match self {
            UpAxis::Y => DQuat::IDENTITY,
            UpAxis::Z => DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2),
        }
    }
}

/// A joint hierarchy with its channel layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
    pub num_channels: usize,
}

/// A local pose: per joint, translation (file units) and rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub translations: Vec<DVec3>,
    pub rotations: Vec<DQuat>,
}

impl Skeleton {
    pub fn num_joints(&self) -> usize {
        self.joints.len()
    }

    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The local pose of one frame, given that frame's channel values.
    pub fn pose_from_channels(&self, frame: &[f32]) -> Pose {
        let mut pose = Pose {
            translations: Vec::with_capacity(self.joints.len()),
            rotations: Vec::with_capacity(self.joints.len()),
        };
        for joint in &self.joints {
            let (t, r) = local_transform(joint, frame);
            pose.translations.push(t);
            pose.rotations.push(r);
        }
        pose
    }

    /// Channel values for a pose, in this skeleton's channel layout. Rotations are decomposed
    /// into the joint's channel order; a joint with fewer than three rotation channels keeps
    /// only the part of its rotation those axes can express.
    pub fn channels_from_pose(&self, pose: &Pose, out: &mut Vec<f32>) {
        for j in 0..self.joints.len() {
            self.joint_channels_from_pose(j, pose, out);
        }
    }

    /// [`Skeleton::channels_from_pose`] for joint `j` alone.
    fn joint_channels_from_pose(&self, j: usize, pose: &Pose, out: &mut Vec<f32>) {
        let joint = &self.joints[j];
        let offset = DVec3::from_array(joint.offset);
        let delta = pose.translations[j] - offset;
        let mut axes = [Axis::X; 3];
        let mut n = 0;
        for c in &joint.channels {
            if let Channel::Rotation(a) = c {
                if n < 3 {
                    axes[n] = *a;
                }
                n += 1;
            }
        }
        let (short, long): ([f64; 3], Vec<f64>);
        let angles: &[f64] = if n <= 3 {
            short = euler_angles_deg_3(pose.rotations[j], &axes[..n]);
            &short[..n]
        } else {
            // More than three rotation channels (rare): the general decomposition.
            let rot_axes: Vec<Axis> = joint
                .channels
                .iter()
                .filter_map(|c| if let Channel::Rotation(a) = c { Some(*a) } else { None })
                .collect();
            long = euler_angles_deg(pose.rotations[j], &rot_axes);
            &long
        };
        let mut k = 0;
        for c in &joint.channels {
            match c {
                Channel::Position(a) => out.push(delta.dot(a.unit()) as f32),
                Channel::Rotation(_) => {
                    out.push(angles[k] as f32);
                    k += 1;
                }
            }
        }
    }

    /// World positions of every joint for one local pose (file units, source axes).
    pub fn world_positions_of_pose(&self, pose: &Pose, out: &mut Vec<DVec3>) {
        out.clear();
        let mut world_rot: Vec<DQuat> = Vec::with_capacity(self.joints.len());
        for (j, joint) in self.joints.iter().enumerate() {
            let (pos, rot) = match joint.parent {
                None => (pose.translations[j], pose.rotations[j]),
                Some(p) => {
                    let pr = world_rot[p];
                    (out[p] + pr * pose.translations[j], pr * pose.rotations[j])
                }
            };
            out.push(pos);
            world_rot.push(rot);
        }
    }

    /// Height of the rest pose (all channels zero), in file units: the vertical span of joints
    /// and end sites along `up`.
    pub fn rest_height(&self, up: UpAxis) -> f64 {
        let zero = vec![0.0f32; self.num_channels];
        let pose = self.pose_from_channels(&zero);
        let mut world = Vec::new();
        self.world_positions_of_pose(&pose, &mut world);
        let to_y = up.to_y_up();
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut world_rot = Vec::with_capacity(self.joints.len());
        for (j, joint) in self.joints.iter().enumerate() {
            let r = match joint.parent {
                None => pose.rotations[j],
                Some(p) => world_rot[p] * pose.rotations[j],
            };
            world_rot.push(r);
            let mut pts = vec![world[j]];
            if let Some(e) = joint.end_site {
                pts.push(world[j] + r * DVec3::from_array(e));
            }
            for p in pts {
                let y = (to_y * p).y;
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
        if hi > lo { hi - lo } else { 0.0 }
    }

    /// Indices of joints whose channels change at some frame (the "moving" joints).
    pub fn moving_joints(&self, channels: &[f32], frames: usize) -> Vec<bool> {
        let nc = self.num_channels;
        let mut varies = vec![false; nc];
        if frames > 0 {
            let first = &channels[..nc];
            for f in 1..frames {
                let row = &channels[f * nc..(f + 1) * nc];
                for c in 0..nc {
                    if !varies[c] && (row[c] - first[c]).abs() > 1e-6 {
                        varies[c] = true;
                    }
                }
            }
        }
        self.joints.iter().map(|j| (j.first_channel..j.first_channel + j.channels.len()).any(|c| varies[c])).collect()
    }
}

/// Local translation (file units) and rotation of one joint from one frame's channels.
#[inline]
pub fn local_transform(joint: &Joint, frame: &[f32]) -> (DVec3, DQuat) {
    local_transform_of(joint, &frame[joint.first_channel..joint.first_channel + joint.channels.len()])
}

/// [`local_transform`] from the joint's own channel values (`joint.channels.len()` of them).
fn local_transform_of(joint: &Joint, values: &[f32]) -> (DVec3, DQuat) {
    let mut t = DVec3::from_array(joint.offset);
    let mut r = DQuat::IDENTITY;
    for (k, c) in joint.channels.iter().enumerate() {
        let v = values[k] as f64;
        match c {
            Channel::Position(a) => t += a.unit() * v,
            Channel::Rotation(a) => r *= DQuat::from_axis_angle(a.unit(), v.to_radians()),
        }
    }
    (t, r.normalize())
}

/// The rotation vector of `q` (axis times angle, radians; the quaternion logarithm times 2),
/// taking the shorter way round.
pub fn rotation_vector(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-12 {
        return v;
    }
    v * (2.0 * s.atan2(q.w) / s)
}

/// Decomposes `q` into angles (degrees) about `axes`, applied in the listed order
/// (`q = R(axes[0]) * R(axes[1]) * R(axes[2])`). Handles 0 to 3 axes; three distinct axes are
/// exact (away from gimbal lock), fewer keep the best single/twin-axis approximation.
pub fn euler_angles_deg(q: DQuat, axes: &[Axis]) -> Vec<f64> {
    if axes.len() <= 3 {
        return euler_angles_deg_3(q, axes)[..axes.len()].to_vec();
    }
    successive_twists(q, axes)
}

/// [`euler_angles_deg`] for up to three axes, without allocating (unused entries are 0).
pub fn euler_angles_deg_3(q: DQuat, axes: &[Axis]) -> [f64; 3] {
    match axes {
        [] => [0.0; 3],
        [a] => [twist_angle(q, a.unit()).to_degrees(), 0.0, 0.0],
        [a, b] => {
            // Take the swing-twist: first angle about a, then the rest about b.
            let first = twist_angle(q, a.unit());
            let rest = DQuat::from_axis_angle(a.unit(), -first) * q;
            [first.to_degrees(), twist_angle(rest, b.unit()).to_degrees(), 0.0]
        }
        [a, b, c] if a != b && b != c && a != c => {
            let (x, y, z) = tait_bryan(q, *a, *b, *c);
            [x.to_degrees(), y.to_degrees(), z.to_degrees()]
        }
        _ => {
            let v = successive_twists(q, axes);
            [v[0], v.get(1).copied().unwrap_or(0.0), v.get(2).copied().unwrap_or(0.0)]
        }
    }
}

/// Repeated axes (rare): successive twists, each taken out before the next.
fn successive_twists(q: DQuat, axes: &[Axis]) -> Vec<f64> {
    let mut rest = q;
    let mut out = Vec::with_capacity(axes.len());
    for a in axes {
        let ang = twist_angle(rest, a.unit());
        out.push(ang.to_degrees());
        rest = DQuat::from_axis_angle(a.unit(), -ang) * rest;
    }
    out
}

/// Angle of the twist of `q` about `axis` (radians, in (-pi, pi]).
fn twist_angle(q: DQuat, axis: DVec3) -> f64 {
    let v = DVec3::new(q.x, q.y, q.z);
    let p = axis * v.dot(axis);
    2.0 * p.dot(axis).atan2(q.w)
}

/// Tait-Bryan decomposition `q = R(a, t1) * R(b, t2) * R(c, t3)` for distinct axes.
fn tait_bryan(q: DQuat, a: Axis, b: Axis, c: Axis) -> (f64, f64, f64) {
    let m = glam::DMat3::from_quat(q);
    let idx = |ax: Axis| match ax {
        Axis::X => 0usize,
        Axis::Y => 1,
        Axis::Z => 2,
    };
    let (i, j, k) = (idx(a), idx(b), idx(c));
    // Parity: +1 for cyclic (XYZ, YZX, ZXY), -1 otherwise.
    let sign = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    // m.col(col).row -> element (row, col).
    let e = |row: usize, col: usize| m.col(col)[row];
    // For R = Ra(t1) Rb(t2) Rc(t3): element (i,k) = sign * sin(t2).
    let s2 = (sign * e(i, k)).clamp(-1.0, 1.0);
    let t2 = s2.asin();
    if s2.abs() < 1.0 - 1e-9 {
        let t1 = (-sign * e(j, k)).atan2(e(k, k));
        let t3 = (-sign * e(i, j)).atan2(e(i, i));
        (t1, t2, t3)
    } else {
        // Gimbal lock: put everything into t1.
        let t1 = (sign * e(k, j)).atan2(e(j, j));
        (t1, t2, 0.0)
    }
}

/// Walks frames of channel values and calls `visit` with every joint's world position and
/// rotation (metres, Y up) for each frame.
fn for_each_world_pose(
    skeleton: &Skeleton,
    channels: &[f32],
    frames: usize,
    unit_scale: f64,
    up: UpAxis,
    visit: impl FnMut(&[DVec3], &[DQuat]),
) {
    for_each_world_pose_of(skeleton, channels, frames, unit_scale, up, None, visit)
}

/// [`for_each_world_pose`] for the joints `needed` marks only (with all their ancestors marked
/// too); the others keep stale values.
fn for_each_world_pose_of(
    skeleton: &Skeleton,
    channels: &[f32],
    frames: usize,
    unit_scale: f64,
    up: UpAxis,
    needed: Option<&[bool]>,
    mut visit: impl FnMut(&[DVec3], &[DQuat]),
) {
    let nj = skeleton.joints.len();
    let nc = skeleton.num_channels;
    let base = up.to_y_up();
    let mut world_rot = vec![DQuat::IDENTITY; nj];
    let mut world_pos = vec![DVec3::ZERO; nj];
    for f in 0..frames {
        let frame = &channels[f * nc..(f + 1) * nc];
        for (j, joint) in skeleton.joints.iter().enumerate() {
            if needed.is_some_and(|n| !n[j]) {
                continue;
            }
            let (t, r) = local_transform(joint, frame);
            let t = t * unit_scale;
            match joint.parent {
                None => {
                    world_pos[j] = base * t;
                    world_rot[j] = base * r;
                }
                Some(p) => {
                    world_pos[j] = world_pos[p] + world_rot[p] * t;
                    world_rot[j] = world_rot[p] * r;
                }
            }
        }
        visit(&world_pos, &world_rot);
    }
}

/// Forward kinematics over many frames: world positions (metres, Y up) of every joint.
///
/// `channels` holds `frames * skeleton.num_channels` values. The output holds
/// `frames * skeleton.num_joints()` positions, frame-major.
pub fn forward_kinematics(
    skeleton: &Skeleton,
    channels: &[f32],
    frames: usize,
    unit_scale: f64,
    up: UpAxis,
) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(frames * skeleton.joints.len());
    for_each_world_pose(skeleton, channels, frames, unit_scale, up, |pos, _| {
        out.extend(pos.iter().map(|p| p.as_vec3()))
    });
    out
}

/// A point of a skeleton: a joint, or the end site below a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointRef {
    Joint(usize),
    EndSite(usize),
}

/// Forward kinematics of a few points only (joints or end sites), walking just the joints they
/// hang from: `frames * points.len()` positions, metres, Y up, frame-major.
pub fn forward_kinematics_points(
    skeleton: &Skeleton,
    channels: &[f32],
    frames: usize,
    unit_scale: f64,
    up: UpAxis,
    points: &[PointRef],
) -> Vec<Vec3> {
    let mut needed = vec![false; skeleton.joints.len()];
    for p in points {
        let mut j = Some(match *p {
            PointRef::Joint(j) | PointRef::EndSite(j) => j,
        });
        while let Some(k) = j {
            if needed[k] {
                break;
            }
            needed[k] = true;
            j = skeleton.joints[k].parent;
        }
    }
    let ends: Vec<DVec3> = points
        .iter()
        .map(|p| match *p {
            PointRef::EndSite(j) => {
                skeleton.joints[j].end_site.map(|e| DVec3::from_array(e) * unit_scale).unwrap_or(DVec3::ZERO)
            }
            PointRef::Joint(_) => DVec3::ZERO,
        })
        .collect();
    let mut out = Vec::with_capacity(frames * points.len());
    for_each_world_pose_of(skeleton, channels, frames, unit_scale, up, Some(&needed), |pos, rot| {
        out.extend(points.iter().zip(&ends).map(|(p, e)| match *p {
            PointRef::Joint(j) => pos[j].as_vec3(),
            PointRef::EndSite(j) => (pos[j] + rot[j] * *e).as_vec3(),
        }))
    });
    out
}

/// Forward kinematics that also places every `End Site` (toes, head top, finger tips) as an
/// extra point after the joints. Returns positions (`frames * points`, metres, Y up) and the
/// parent of each point (end sites hang from their joint).
pub fn forward_kinematics_with_end_sites(
    skeleton: &Skeleton,
    channels: &[f32],
    frames: usize,
    unit_scale: f64,
    up: UpAxis,
) -> (Vec<Vec3>, Vec<Option<usize>>) {
    let ends: Vec<(usize, DVec3)> = skeleton
        .joints
        .iter()
        .enumerate()
        .filter_map(|(j, joint)| joint.end_site.map(|e| (j, DVec3::from_array(e) * unit_scale)))
        .collect();
    let mut out = Vec::with_capacity(frames * (skeleton.joints.len() + ends.len()));
    for_each_world_pose(skeleton, channels, frames, unit_scale, up, |pos, rot| {
        out.extend(pos.iter().map(|p| p.as_vec3()));
        out.extend(ends.iter().map(|&(j, e)| (pos[j] + rot[j] * e).as_vec3()));
    });
    (out, point_parents(skeleton))
}

/// The parent of every point [`forward_kinematics_with_end_sites`] places: each joint's, then
/// for each end site its joint.
pub fn point_parents(skeleton: &Skeleton) -> Vec<Option<usize>> {
    let mut parents: Vec<Option<usize>> = skeleton.joints.iter().map(|j| j.parent).collect();
    parents.extend(skeleton.joints.iter().enumerate().filter(|(_, j)| j.end_site.is_some()).map(|(j, _)| Some(j)));
    parents
}

/// How a joint's local transform is read from a pose in [`PoseKinematics`].
#[derive(Clone, Copy, Debug, PartialEq)]
enum PoseRead {
    /// The pose's rotation; the translation is the offset (no position channels).
    Rotation,
    /// The pose's rotation and translation (three position channels).
    RotationAndTranslation,
    /// Through the joint's channel values, as a file would hold them: channels that cannot
    /// hold every rotation or translation (fewer than three distinct rotation axes, more than
    /// three, or position channels on some axes only) let the joint move only as they can.
    Channels,
}

/// Forward kinematics straight from local poses (the blended poses of an assembly) rather than
/// from channel values: per pose, the world position of every joint and then of every end site
/// (metres, Y up), the points [`forward_kinematics_with_end_sites`] gives for the pose's
/// channels. A joint whose channels can hold any rotation reads its rotation from the pose, so
/// the points differ from those of the channels only by the channels' rounding (f32 degrees);
/// the others go through their channel values.
pub struct PoseKinematics<'s> {
    skeleton: &'s Skeleton,
    unit_scale: f64,
    base: DQuat,
    read: Vec<PoseRead>,
    ends: Vec<(usize, DVec3)>,
    world_pos: Vec<DVec3>,
    world_rot: Vec<DQuat>,
    values: Vec<f32>,
}

impl<'s> PoseKinematics<'s> {
    pub fn new(skeleton: &'s Skeleton, unit_scale: f64, up: UpAxis) -> PoseKinematics<'s> {
        let distinct =
            |axes: &[Axis]| axes.len() == 3 && axes[0] != axes[1] && axes[1] != axes[2] && axes[0] != axes[2];
        let read = skeleton
            .joints
            .iter()
            .map(|j| {
                let rot: Vec<Axis> = j
                    .channels
                    .iter()
                    .filter_map(|c| if let Channel::Rotation(a) = c { Some(*a) } else { None })
                    .collect();
                let pos: Vec<Axis> = j
                    .channels
                    .iter()
                    .filter_map(|c| if let Channel::Position(a) = c { Some(*a) } else { None })
                    .collect();
                match (distinct(&rot), pos.len()) {
                    (true, 0) => PoseRead::Rotation,
                    (true, 3) if distinct(&pos) => PoseRead::RotationAndTranslation,
                    _ => PoseRead::Channels,
                }
            })
            .collect();
        let ends = skeleton
            .joints
            .iter()
            .enumerate()
            .filter_map(|(j, joint)| joint.end_site.map(|e| (j, DVec3::from_array(e) * unit_scale)))
            .collect();
        let nj = skeleton.joints.len();
        PoseKinematics {
            skeleton,
            unit_scale,
            base: up.to_y_up(),
            read,
            ends,
            world_pos: vec![DVec3::ZERO; nj],
            world_rot: vec![DQuat::IDENTITY; nj],
            values: Vec::new(),
        }
    }

    /// Points per pose: joints, then end sites.
    pub fn points(&self) -> usize {
        self.skeleton.joints.len() + self.ends.len()
    }

    /// Appends the points of `pose`.
    pub fn push_points(&mut self, pose: &Pose, out: &mut Vec<Vec3>) {
        for (j, joint) in self.skeleton.joints.iter().enumerate() {
            let (t, r) = match self.read[j] {
                PoseRead::Rotation => (DVec3::from_array(joint.offset), pose.rotations[j]),
                PoseRead::RotationAndTranslation => (pose.translations[j], pose.rotations[j]),
                PoseRead::Channels => {
                    self.values.clear();
                    self.skeleton.joint_channels_from_pose(j, pose, &mut self.values);
                    local_transform_of(joint, &self.values)
                }
            };
            let t = t * self.unit_scale;
            match joint.parent {
                None => {
                    self.world_pos[j] = self.base * t;
                    self.world_rot[j] = self.base * r;
                }
                Some(p) => {
                    self.world_pos[j] = self.world_pos[p] + self.world_rot[p] * t;
                    self.world_rot[j] = self.world_rot[p] * r;
                }
            }
        }
        out.extend(self.world_pos.iter().map(|p| p.as_vec3()));
        out.extend(self.ends.iter().map(|&(j, e)| (self.world_pos[j] + self.world_rot[j] * e).as_vec3()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn axis_of(i: usize) -> Axis {
        [Axis::X, Axis::Y, Axis::Z][i % 3]
    }

    /// Rotation matrix about one axis, written out by hand (no quaternions involved).
    fn rot_matrix(axis: Axis, deg: f64) -> [[f64; 3]; 3] {
        let (s, c) = deg.to_radians().sin_cos();
        match axis {
            Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
            Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
            Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        m
    }

    fn matvec(a: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
    }

    fn joint(name: &str, parent: Option<usize>, offset: [f64; 3], channels: Vec<Channel>, first: usize) -> Joint {
        Joint { name: name.into(), parent, offset, channels, first_channel: first, end_site: None }
    }

    #[test]
    fn two_joint_chain_matches_hand_computation() {
        // Root at (1,2,3) rotated 90 deg about Z; child offset (0,1,0) rotated 90 deg about X;
        // grandchild offset (0,0,2).
        use Channel::*;
        let skel = Skeleton {
            joints: vec![
                joint(
                    "root",
                    None,
                    [0.0, 0.0, 0.0],
                    vec![
                        Position(Axis::X),
                        Position(Axis::Y),
                        Position(Axis::Z),
                        Rotation(Axis::Z),
                        Rotation(Axis::X),
                        Rotation(Axis::Y),
                    ],
                    0,
                ),
                joint("a", Some(0), [0.0, 1.0, 0.0], vec![Rotation(Axis::Z), Rotation(Axis::X), Rotation(Axis::Y)], 6),
                joint("b", Some(1), [0.0, 0.0, 2.0], vec![], 9),
            ],
            num_channels: 9,
        };
        let frame = [1.0f32, 2.0, 3.0, 90.0, 0.0, 0.0, 0.0, 90.0, 0.0];
        let p = forward_kinematics(&skel, &frame, 1, 1.0, UpAxis::Y);
        // Root: (1,2,3). Joint a: root + Rz(90)*(0,1,0) = (1,2,3) + (-1,0,0) = (0,2,3).
        // Joint b: a + Rz(90)*Rx(90)*(0,0,2). Rx(90)*(0,0,2) = (0,-2,0); Rz(90)*(0,-2,0) = (2,0,0).
        let expect = [[1.0, 2.0, 3.0], [0.0, 2.0, 3.0], [2.0, 2.0, 3.0]];
        for (got, want) in p.iter().zip(expect) {
            for k in 0..3 {
                assert!((got[k] as f64 - want[k]).abs() < 1e-5, "{got:?} vs {want:?}");
            }
        }
        // Scale 2 doubles every position; Z-up turns (x,y,z) into (x,z,-y).
        let p2 = forward_kinematics(&skel, &frame, 1, 2.0, UpAxis::Z);
        assert!((p2[2] - Vec3::new(4.0, 6.0, -4.0)).length() < 1e-4, "{:?}", p2[2]);
    }

    proptest! {
        #[test]
        fn channel_order_composes_like_matrices(
            order in prop::sample::select(vec![[0usize,1,2],[0,2,1],[1,0,2],[1,2,0],[2,0,1],[2,1,0]]),
            angles in prop::array::uniform3(-179.0f64..179.0),
            v in prop::array::uniform3(-2.0f64..2.0),
        ) {
            let axes: Vec<Axis> = order.iter().map(|&i| axis_of(i)).collect();
            let channels: Vec<Channel> = axes.iter().map(|&a| Channel::Rotation(a)).collect();
            let j = joint("j", None, [0.0; 3], channels, 0);
            let frame: Vec<f32> = angles.iter().map(|&a| a as f32).collect();
            let (_, q) = local_transform(&j, &frame);
            let m = matmul(matmul(rot_matrix(axes[0], frame[0] as f64), rot_matrix(axes[1], frame[1] as f64)), rot_matrix(axes[2], frame[2] as f64));
            let want = matvec(m, v);
            let got = q * DVec3::from_array(v);
            for k in 0..3 {
                prop_assert!((got[k] - want[k]).abs() < 1e-9, "{:?} {:?}", got, want);
            }
        }

        #[test]
        fn euler_decomposition_recomposes(
            order in prop::sample::select(vec![[0usize,1,2],[0,2,1],[1,0,2],[1,2,0],[2,0,1],[2,1,0]]),
            angles in prop::array::uniform3(-170.0f64..170.0),
        ) {
            let axes: Vec<Axis> = order.iter().map(|&i| axis_of(i)).collect();
            let q = DQuat::from_axis_angle(axes[0].unit(), angles[0].to_radians())
                * DQuat::from_axis_angle(axes[1].unit(), angles[1].to_radians())
                * DQuat::from_axis_angle(axes[2].unit(), angles[2].to_radians());
            let back = euler_angles_deg(q, &axes);
            let q2 = DQuat::from_axis_angle(axes[0].unit(), back[0].to_radians())
                * DQuat::from_axis_angle(axes[1].unit(), back[1].to_radians())
                * DQuat::from_axis_angle(axes[2].unit(), back[2].to_radians());
            prop_assert!(q.dot(q2).abs() > 1.0 - 1e-9, "{:?} -> {:?}", angles, back);
        }

        /// Points placed straight from a pose are the points of the pose's channel values, on a
        /// skeleton whose joints hold every kind of channel layout: the full six, three
        /// rotations, one rotation axis, two, a position on one axis only, none, and end sites.
        #[test]
        fn points_from_poses_are_the_points_of_their_channels(
            rotations in prop::collection::vec((prop::array::uniform3(-1.0f64..1.0), -3.1f64..3.1), 7),
            translations in prop::collection::vec(prop::array::uniform3(-30.0f64..30.0), 7),
            scale in prop::sample::select(vec![0.01f64, 0.0254, 1.0]),
            z_up in any::<bool>(),
        ) {
            use Channel::*;
            let mut joints = vec![
                joint(
                    "root",
                    None,
                    [0.0, 90.0, 0.0],
                    vec![
                        Position(Axis::X),
                        Position(Axis::Y),
                        Position(Axis::Z),
                        Rotation(Axis::Z),
                        Rotation(Axis::X),
                        Rotation(Axis::Y),
                    ],
                    0,
                ),
                joint("spine", Some(0), [0.0, 10.0, 1.0], vec![Rotation(Axis::Z), Rotation(Axis::Y), Rotation(Axis::X)], 6),
                joint("elbow", Some(1), [12.0, 0.0, 0.0], vec![Rotation(Axis::Y)], 9),
                joint("wrist", Some(2), [10.0, 0.0, 0.0], vec![Rotation(Axis::X), Rotation(Axis::Z)], 10),
                joint("slide", Some(1), [0.0, 5.0, 0.0], vec![Position(Axis::Y), Rotation(Axis::X), Rotation(Axis::Y), Rotation(Axis::Z)], 12),
                joint("stiff", Some(4), [0.0, 4.0, 2.0], vec![], 16),
                joint("head", Some(5), [0.0, 6.0, 0.0], vec![Rotation(Axis::X), Rotation(Axis::Y), Rotation(Axis::Z)], 16),
            ];
            joints[3].end_site = Some([4.0, 0.0, 0.0]);
            joints[6].end_site = Some([0.0, 7.0, 1.0]);
            let skel = Skeleton { joints, num_channels: 19 };
            let pose = Pose {
                translations: translations.iter().map(|t| DVec3::from_array(*t)).collect(),
                rotations: rotations.iter().map(|(axis, angle)| {
                    let a = DVec3::from_array(*axis);
                    if a.length() < 1e-3 { DQuat::IDENTITY } else { DQuat::from_axis_angle(a.normalize(), *angle) }
                }).collect(),
            };
            let up = if z_up { UpAxis::Z } else { UpAxis::Y };
            let mut channels = Vec::new();
            skel.channels_from_pose(&pose, &mut channels);
            let (want, parents) = forward_kinematics_with_end_sites(&skel, &channels, 1, scale, up);
            let mut kin = PoseKinematics::new(&skel, scale, up);
            let mut got = Vec::new();
            kin.push_points(&pose, &mut got);
            prop_assert_eq!(got.len(), kin.points());
            prop_assert_eq!(point_parents(&skel), parents);
            prop_assert_eq!(got.len(), want.len());
            // The channels round angles to f32 degrees: well under a micrometre per metre.
            let tol = 1e-5 * (1.0 + 200.0 * scale) as f32;
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                prop_assert!((*g - *w).length() < tol, "point {}: {:?} vs {:?}", i, g, w);
            }
        }
    }
}
