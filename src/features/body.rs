//! The body as features see it: which joints count, the links between them, and per frame the
//! joint positions and link vectors in the dancer's own facing frame (root at the origin, root
//! facing +Z, Y up). Facing is the yaw of the root joint's rotation applied to +Z, the forward
//! direction of a BVH rest pose.

use glam::{DQuat, DVec3, Vec3};

use super::FeatureSettings;
use super::connectivity::LinkStates;
use crate::ids::TakeId;
use crate::motion::MotionDatabase;
use crate::motion::skeleton::local_transform;

/// A link (bone) between two body joints.
#[derive(Clone, Debug)]
pub struct Link {
    /// Indices into the body joint list (0 = root).
    pub parent: usize,
    pub child: usize,
    pub parent_name: String,
    pub child_name: String,
    /// Normalised weight beta.
    pub beta: f64,
}

/// The body joints of a database and how to find them in each skeleton.
pub struct BodyFrames {
    /// Names of the feature joints (moving, weighted, present in every skeleton), root excluded.
    pub joint_names: Vec<String>,
    /// Per skeleton: skeleton joint index of the root and of each feature joint (body order:
    /// root first, then `joint_names`).
    pub body_index: Vec<Vec<usize>>,
    pub links: Vec<Link>,
}

impl BodyFrames {
    pub fn new(db: &MotionDatabase, settings: &FeatureSettings) -> BodyFrames {
        let first = &db.skeletons[0];
        // Feature joints: alpha > 0 in every skeleton that has them, present in all, not root.
        let joint_names: Vec<String> = first
            .joints
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(j, joint)| {
                db.alpha[0][*j] > 0.0
                    && db
                        .skeletons
                        .iter()
                        .zip(&db.alpha)
                        .all(|(s, a)| s.joint_index(&joint.name).is_some_and(|k| a[k] > 0.0 && k != 0))
            })
            .map(|(_, joint)| joint.name.clone())
            .collect();
        let body_index: Vec<Vec<usize>> = db
            .skeletons
            .iter()
            .map(|s| {
                let mut v = vec![0usize];
                v.extend(joint_names.iter().map(|n| s.joint_index(n).unwrap_or(0)));
                v
            })
            .collect();
        // Links: each feature joint to its nearest body ancestor, in the first skeleton.
        let body_of_skel: Vec<Option<usize>> =
            (0..first.num_joints()).map(|j| body_index[0].iter().position(|&b| b == j)).collect();
        let mut links = Vec::new();
        for (b, &sj) in body_index[0].iter().enumerate().skip(1) {
            let mut p = first.joints[sj].parent;
            while let Some(pj) = p {
                if let Some(pb) = body_of_skel[pj] {
                    let child_name = first.joints[sj].name.clone();
                    let beta = settings.link_weights.get(&child_name).copied().unwrap_or(settings.default_link_weight);
                    links.push(Link {
                        parent: pb,
                        child: b,
                        parent_name: first.joints[pj].name.clone(),
                        child_name,
                        beta,
                    });
                    break;
                }
                p = first.joints[pj].parent;
            }
        }
        let total: f64 = links.iter().map(|l| l.beta.max(0.0)).sum();
        let count = links.len().max(1) as f64;
        for l in &mut links {
            l.beta = if total > 0.0 { l.beta.max(0.0) / total } else { 1.0 / count };
        }
        BodyFrames { joint_names, body_index, links }
    }

    pub fn body_joints(&self) -> usize {
        self.joint_names.len() + 1
    }

    /// Yaw (radians) that turns the root's facing at `frame` of `take` onto +Z.
    pub fn facing_yaw(db: &MotionDatabase, take: TakeId, frame: usize) -> f64 {
        let t = &db.takes[take];
        let skel = &db.skeletons[t.skeleton];
        let ch = t.frame_channels(frame, skel.num_channels);
        let (_, r) = local_transform(&skel.joints[0], ch);
        let r = t.up_axis.to_y_up() * r;
        facing_yaw_of(r)
    }

    /// Body joint positions of one frame, root-relative, turned by `-yaw` about Y.
    pub fn normalised_positions(&self, db: &MotionDatabase, take: TakeId, frame: usize, yaw: f64, out: &mut Vec<Vec3>) {
        let t = &db.takes[take];
        normalise(&self.body_index[t.skeleton], t.frame_positions(frame), yaw, out);
    }

    /// Link vectors of one frame in that frame's own facing frame.
    pub fn link_vectors(&self, db: &MotionDatabase, take: TakeId, frame: usize, scratch: &mut Vec<Vec3>) -> Vec<Vec3> {
        let yaw = Self::facing_yaw(db, take, frame);
        self.normalised_positions(db, take, frame, yaw, scratch);
        self.links.iter().map(|l| scratch[l.child] - scratch[l.parent]).collect()
    }

    /// Link states at the last frame of every segment (ends) and the first frame (starts).
    pub fn link_states(&self, db: &MotionDatabase) -> (LinkStates, LinkStates) {
        let n = db.segments.len();
        let beta: Vec<f32> = self.links.iter().map(|l| l.beta as f32).collect();
        let mut ends = LinkStates::new(n, beta.clone());
        let mut starts = LinkStates::new(n, beta);
        let mut scratch = Vec::new();
        for (k, s) in db.segments.iter().enumerate() {
            let b = boundary(s, |f| self.link_vectors(db, s.take, f, &mut scratch));
            ends.set(k, &b.0, &b.1);
            starts.set(k, &b.2, &b.3);
        }
        (ends, starts)
    }

    /// The link states (end, start; one segment each) of segment `seg` danced mirrored
    /// ([`crate::motion::mirror`]): from the mirrored poses' own joint positions and facing,
    /// as [`BodyFrames::link_states`] finds the segment's.
    pub fn mirrored_link_states(
        &self,
        db: &MotionDatabase,
        seg: usize,
        mirror: &crate::motion::mirror::Mirror,
    ) -> (LinkStates, LinkStates) {
        let s = &db.segments[seg];
        let t = &db.takes[s.take];
        let skel = &db.skeletons[t.skeleton];
        let idx = &self.body_index[t.skeleton];
        let mut scratch = Vec::new();
        let b = boundary(s, |f| {
            let pose = mirror.pose(skel, &skel.pose_from_channels(t.frame_channels(f, skel.num_channels)));
            let mut ch = Vec::with_capacity(skel.num_channels);
            skel.channels_from_pose(&pose, &mut ch);
            let p = crate::motion::skeleton::forward_kinematics(skel, &ch, 1, t.unit_scale, t.up_axis);
            let (_, r) = local_transform(&skel.joints[0], &ch);
            normalise(idx, &p, facing_yaw_of(t.up_axis.to_y_up() * r), &mut scratch);
            self.links.iter().map(|l| scratch[l.child] - scratch[l.parent]).collect()
        });
        let beta: Vec<f32> = self.links.iter().map(|l| l.beta as f32).collect();
        let (mut ends, mut starts) = (LinkStates::new(1, beta.clone()), LinkStates::new(1, beta));
        ends.set(0, &b.0, &b.1);
        starts.set(0, &b.2, &b.3);
        (ends, starts)
    }
}

/// A segment's boundary: link vectors and velocities at its last frame, then at its first,
/// from `vectors(frame)` (the link vectors of a frame of its take).
fn boundary(
    s: &crate::motion::Segment,
    mut vectors: impl FnMut(usize) -> Vec<Vec3>,
) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
    let last = s.end_frame - 1;
    let v_last = vectors(last);
    let v_prev = vectors(last.saturating_sub(1).max(s.start_frame));
    let vel_end: Vec<Vec3> = v_last.iter().zip(&v_prev).map(|(a, b)| *a - *b).collect();
    let first = s.start_frame;
    let v_first = vectors(first);
    let v_next = vectors((first + 1).min(s.end_frame - 1));
    let vel_start: Vec<Vec3> = v_next.iter().zip(&v_first).map(|(a, b)| *a - *b).collect();
    (v_last, vel_end, v_first, vel_start)
}

/// The body joints (`idx` into the frame's points `p`, root first) root-relative, turned by
/// `-yaw` about Y, into `out`.
fn normalise(idx: &[usize], p: &[Vec3], yaw: f64, out: &mut Vec<Vec3>) {
    out.clear();
    let root = p[idx[0]];
    let rot = DQuat::from_rotation_y(-yaw).as_quat();
    for &j in idx {
        out.push(rot * (p[j] - root));
    }
}

/// Yaw of a world rotation's facing (+Z turned by it), radians; 0 when facing +Z.
pub fn facing_yaw_of(r: DQuat) -> f64 {
    let f = r * DVec3::Z;
    if f.x.abs() < 1e-12 && f.z.abs() < 1e-12 {
        // Facing straight up or down: fall back to the rotated X axis.
        let x = r * DVec3::X;
        return x.x.atan2(x.z) - std::f64::consts::FRAC_PI_2;
    }
    f.x.atan2(f.z)
}
