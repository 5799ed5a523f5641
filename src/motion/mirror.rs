//! Mirroring a motion left-right, through the joint map: what a choreographer means by "the same
//! move to the other side".
//!
//! The mirror plane is the file's Y-Z plane (X negated). X is horizontal whichever axis is up
//! (a Z-up file turns into Y-up about X), so the plane is vertical, and any vertical plane gives
//! the same motion up to a turn about the vertical, which root placement takes out anyway.
//!
//! Each joint takes its counterpart's local rotation, reflected: a rotation by `theta` about
//! axis `a` becomes one by `theta` about `-M a` (M the reflection), that is the quaternion
//! `(w, x, y, z) -> (w, x, -y, -z)`. Position channels take the counterpart's displacement
//! from its offset, reflected. The counterparts come from the joint map: its left and right
//! shoulders and hips are paired, the joints above them up to their common ancestor (the
//! collars, the buttocks) pair level by level, and the subtrees below pair child by child in
//! file order; every other joint is its own counterpart. A skeleton whose two sides differ in
//! shape is refused. The rest offsets are not mirrored: on a skeleton whose offsets are not
//! left-right symmetric the mirrored motion is the counterpart's rotations on this side's
//! bones (the CMU skeletons are symmetric to within the eyes, which are not drawn).

use glam::DQuat;

use super::joint_map::JointMap;
use super::skeleton::{Pose, Skeleton};

/// Why a skeleton cannot be mirrored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MirrorError {
    #[error("cannot mirror: {0}")]
    JointMap(String),
    #[error("cannot mirror: the skeleton's sides differ in shape at {left} and {right}")]
    Asymmetric { left: String, right: String },
}

/// A skeleton's left-right mirror.
#[derive(Clone, Debug, PartialEq)]
pub struct Mirror {
    /// Each joint's counterpart on the other side (itself on the middle line).
    pub counterpart: Vec<usize>,
}

impl Mirror {
    /// The mirror of `skeleton`, its sides found through `map`.
    pub fn of(skeleton: &Skeleton, map: &JointMap) -> Result<Mirror, MirrorError> {
        let parts = map.resolve(skeleton).map_err(|e| MirrorError::JointMap(e.to_string()))?;
        let n = skeleton.num_joints();
        let joint = |p: usize, what: &str| {
            if p < n {
                Ok(p)
            } else {
                Err(MirrorError::JointMap(format!("the {what} the joint map names is an end site, not a joint")))
            }
        };
        let mut counterpart: Vec<usize> = (0..n).collect();
        let seeds = [
            (joint(parts.l_shoulder, "left shoulder")?, joint(parts.r_shoulder, "right shoulder")?),
            (joint(parts.l_hip, "left hip")?, joint(parts.r_hip, "right hip")?),
        ];
        let children: Vec<Vec<usize>> =
            (0..n).map(|j| (0..n).filter(|&c| skeleton.joints[c].parent == Some(j)).collect()).collect();
        let asym = |a: usize, b: usize| MirrorError::Asymmetric {
            left: skeleton.joints[a].name.clone(),
            right: skeleton.joints[b].name.clone(),
        };
        for (l, r) in seeds {
            if l == r {
                return Err(asym(l, r));
            }
            // Up to the common ancestor, level by level.
            let (mut a, mut b) = (l, r);
            for _ in 0..n {
                match (skeleton.joints[a].parent, skeleton.joints[b].parent) {
                    (Some(pa), Some(pb)) if pa == pb => break,
                    (Some(pa), Some(pb)) => {
                        pair(&mut counterpart, a, b);
                        (a, b) = (pa, pb);
                    }
                    _ => return Err(asym(l, r)),
                }
            }
            // The pair below the common ancestor, and both subtrees child by child.
            let mut stack = vec![(a, b)];
            while let Some((x, y)) = stack.pop() {
                pair(&mut counterpart, x, y);
                let (cx, cy) = (&children[x], &children[y]);
                if cx.len() != cy.len() || skeleton.joints[x].channels.len() != skeleton.joints[y].channels.len() {
                    return Err(asym(x, y));
                }
                stack.extend(cx.iter().copied().zip(cy.iter().copied()));
            }
        }
        if (0..n).any(|j| counterpart[counterpart[j]] != j) {
            return Err(MirrorError::JointMap("the left and right sides the joint map names overlap".into()));
        }
        Ok(Mirror { counterpart })
    }

    /// The mirror image of a local pose of `skeleton` (the skeleton this mirror was made for).
    pub fn pose(&self, skeleton: &Skeleton, pose: &Pose) -> Pose {
        let n = self.counterpart.len();
        let mut out = Pose { translations: Vec::with_capacity(n), rotations: Vec::with_capacity(n) };
        for (j, joint) in skeleton.joints.iter().enumerate() {
            let c = self.counterpart[j];
            let own = glam::DVec3::from_array(joint.offset);
            let d = pose.translations[c] - glam::DVec3::from_array(skeleton.joints[c].offset);
            out.translations.push(own + glam::DVec3::new(-d.x, d.y, d.z));
            out.rotations.push(reflect(pose.rotations[c]));
        }
        out
    }
}

fn pair(counterpart: &mut [usize], a: usize, b: usize) {
    counterpart[a] = b;
    counterpart[b] = a;
}

/// A rotation seen in the mirror (X negated): the same angle about the reflected axis, the
/// other way round.
pub fn reflect(q: DQuat) -> DQuat {
    DQuat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn salsa_skeleton() -> Skeleton {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/motion/cmu-salsa-sample/60_01_scaled.bvh.gz");
        crate::motion::bvh::read_bvh(std::path::Path::new(path)).expect("sample BVH").skeleton
    }

    #[test]
    fn salsa_sides_pair_through_the_joint_map() {
        let skel = salsa_skeleton();
        let m = Mirror::of(&skel, &JointMap::default()).unwrap();
        let cp = |name: &str| skel.joints[m.counterpart[skel.joint_index(name).unwrap()]].name.clone();
        assert_eq!(cp("lCollar"), "rCollar");
        assert_eq!(cp("rShldr"), "lShldr");
        assert_eq!(cp("lHand"), "rHand");
        assert_eq!(cp("lThigh"), "rThigh");
        assert_eq!(cp("rFoot"), "lFoot");
        assert_eq!(cp("hip"), "hip");
        assert_eq!(cp("chest"), "chest");
        // Every joint whose name starts with l or r followed by a capital has the other side's.
        for (j, joint) in skel.joints.iter().enumerate() {
            let name = &joint.name;
            let side = |c: char| name.starts_with(c) && name[1..].starts_with(|x: char| x.is_ascii_uppercase());
            if side('l') || side('r') {
                let other = skel.joints[m.counterpart[j]].name.clone();
                assert_eq!(&other[1..], &name[1..], "{name} pairs with {other}");
                assert_ne!(&other[..1], &name[..1], "{name} pairs with itself");
            }
        }
    }

    #[test]
    fn mirrored_pose_is_the_reflection_and_mirroring_twice_gives_it_back() {
        let skel = salsa_skeleton();
        let m = Mirror::of(&skel, &JointMap::default()).unwrap();
        let take = crate::motion::bvh::read_bvh(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/data/motion/cmu-salsa-sample/60_01_scaled.bvh.gz"
        )))
        .unwrap();
        let frame = &take.channels[400 * skel.num_channels..401 * skel.num_channels];
        let pose = skel.pose_from_channels(frame);
        let mirrored = m.pose(&skel, &pose);
        let back = m.pose(&skel, &mirrored);
        for j in 0..skel.num_joints() {
            assert!((back.translations[j] - pose.translations[j]).length() < 1e-9);
            assert!(back.rotations[j].dot(pose.rotations[j]).abs() > 1.0 - 1e-12);
        }
        // World positions: each joint where its counterpart was, reflected in X (the skeleton's
        // offsets are symmetric but for the head's 2 mm and the eyes, which are skipped).
        let world = |p: &Pose| {
            let mut ch = Vec::new();
            skel.channels_from_pose(p, &mut ch);
            crate::motion::skeleton::forward_kinematics(&skel, &ch, 1, 1.0, Default::default())
        };
        let (a, b) = (world(&pose), world(&mirrored));
        let mut moved = 0.0f32;
        for j in (0..skel.num_joints()).filter(|&j| !skel.joints[j].name.contains("Eye")) {
            let want = a[m.counterpart[j]];
            let want = DVec3::new(-want.x as f64, want.y as f64, want.z as f64).as_vec3();
            assert!((b[j] - want).length() < 5e-3, "{}: {:?} against {:?}", skel.joints[j].name, b[j], want);
            moved = moved.max((b[j] - a[j]).length());
        }
        assert!(moved > 0.05, "the mirror moved nothing");
    }

    #[test]
    fn a_skeleton_without_sides_is_refused() {
        let skel = salsa_skeleton();
        let map = JointMap { l_hip: vec!["rThigh".into()], ..JointMap::default() };
        assert!(Mirror::of(&skel, &map).is_err());
    }
}
