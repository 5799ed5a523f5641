//! Body roles (head, hands, feet...) found by joint name, and the geometric (relational)
//! features of Mueller, Roeder & Clausen (2005) that use them.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::motion::skeleton::Skeleton;

/// Candidate joint names for each role; the first present in the skeleton is used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoleNames {
    pub head: Vec<String>,
    pub neck: Vec<String>,
    pub l_shoulder: Vec<String>,
    pub r_shoulder: Vec<String>,
    pub l_elbow: Vec<String>,
    pub r_elbow: Vec<String>,
    pub l_hand: Vec<String>,
    pub r_hand: Vec<String>,
    pub l_hip: Vec<String>,
    pub r_hip: Vec<String>,
    pub l_knee: Vec<String>,
    pub r_knee: Vec<String>,
    /// The ankle (the joint the foot hangs from).
    pub l_ankle: Vec<String>,
    pub r_ankle: Vec<String>,
    /// The joint nearest the toes (a toe joint, else the ankle).
    pub l_toe: Vec<String>,
    pub r_toe: Vec<String>,
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

impl Default for RoleNames {
    /// Names of the CMU "Daz" conversion, the CMU original, Mixamo and SMPL-style skeletons.
    fn default() -> Self {
        Self {
            head: names(&["head", "Head"]),
            neck: names(&["neck", "Neck", "Neck1"]),
            l_shoulder: names(&["lShldr", "LeftArm", "lShoulder", "LeftShoulder", "mixamorig:LeftArm", "L_Shoulder"]),
            r_shoulder: names(&["rShldr", "RightArm", "rShoulder", "RightShoulder", "mixamorig:RightArm", "R_Shoulder"]),
            l_elbow: names(&["lForeArm", "LeftForeArm", "lElbow", "mixamorig:LeftForeArm", "L_Elbow"]),
            r_elbow: names(&["rForeArm", "RightForeArm", "rElbow", "mixamorig:RightForeArm", "R_Elbow"]),
            l_hand: names(&["lHand", "LeftHand", "mixamorig:LeftHand", "L_Wrist"]),
            r_hand: names(&["rHand", "RightHand", "mixamorig:RightHand", "R_Wrist"]),
            l_hip: names(&["lThigh", "LeftUpLeg", "lHip", "mixamorig:LeftUpLeg", "L_Hip"]),
            r_hip: names(&["rThigh", "RightUpLeg", "rHip", "mixamorig:RightUpLeg", "R_Hip"]),
            l_knee: names(&["lShin", "LeftLeg", "lKnee", "mixamorig:LeftLeg", "L_Knee"]),
            r_knee: names(&["rShin", "RightLeg", "rKnee", "mixamorig:RightLeg", "R_Knee"]),
            l_ankle: names(&["lFoot", "LeftFoot", "lAnkle", "mixamorig:LeftFoot", "L_Ankle"]),
            r_ankle: names(&["rFoot", "RightFoot", "rAnkle", "mixamorig:RightFoot", "R_Ankle"]),
            l_toe: names(&["lToe", "LeftToeBase", "LeftToe", "mixamorig:LeftToeBase", "L_Foot", "lFoot", "LeftFoot"]),
            r_toe: names(&["rToe", "RightToeBase", "RightToe", "mixamorig:RightToeBase", "R_Foot", "rFoot", "RightFoot"]),
        }
    }
}

/// Joint indices of the roles in one skeleton (None where no name matched).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BodyRoles {
    pub head: Option<usize>,
    pub neck: Option<usize>,
    pub l_shoulder: Option<usize>,
    pub r_shoulder: Option<usize>,
    pub l_elbow: Option<usize>,
    pub r_elbow: Option<usize>,
    pub l_hand: Option<usize>,
    pub r_hand: Option<usize>,
    pub l_hip: Option<usize>,
    pub r_hip: Option<usize>,
    pub l_knee: Option<usize>,
    pub r_knee: Option<usize>,
    pub l_ankle: Option<usize>,
    pub r_ankle: Option<usize>,
    pub l_toe: Option<usize>,
    pub r_toe: Option<usize>,
}

impl BodyRoles {
    pub fn find(skeleton: &Skeleton, names: &RoleNames) -> BodyRoles {
        let f = |cands: &[String]| cands.iter().find_map(|n| skeleton.joint_index(n));
        BodyRoles {
            head: f(&names.head),
            neck: f(&names.neck),
            l_shoulder: f(&names.l_shoulder),
            r_shoulder: f(&names.r_shoulder),
            l_elbow: f(&names.l_elbow),
            r_elbow: f(&names.r_elbow),
            l_hand: f(&names.l_hand),
            r_hand: f(&names.r_hand),
            l_hip: f(&names.l_hip),
            r_hip: f(&names.r_hip),
            l_knee: f(&names.l_knee),
            r_knee: f(&names.r_knee),
            l_ankle: f(&names.l_ankle),
            r_ankle: f(&names.r_ankle),
            l_toe: f(&names.l_toe),
            r_toe: f(&names.r_toe),
        }
    }

    /// Whether every role the geometric features need was found.
    pub fn complete(&self) -> bool {
        [self.head, self.neck, self.l_shoulder, self.r_shoulder, self.l_elbow, self.r_elbow, self.l_hand, self.r_hand, self.l_hip, self.r_hip, self.l_knee, self.r_knee, self.l_ankle, self.r_ankle]
            .iter()
            .all(Option::is_some)
    }
}

/// Number of geometric features.
pub const GEOMETRIC_DIM: usize = 22;

fn angle_deg(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let u = (a - b).normalize_or_zero();
    let v = (c - b).normalize_or_zero();
    u.dot(v).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Relational (boolean) features averaged over a clip's frames: the fraction of frames in
/// which each relation holds. Positions are world, metres, Y up, `frames x joints`.
pub fn geometric_features(positions: &[Vec3], joints: usize, frame_time_s: f64, r: &BodyRoles) -> Option<Vec<f32>> {
    if !r.complete() {
        return None;
    }
    let frames = positions.len() / joints.max(1);
    if frames < 3 {
        return None;
    }
    let g = |f: usize, j: Option<usize>| positions[f * joints + j.unwrap_or(0)];
    let dt = frame_time_s as f32;
    let speed = |f: usize, j: Option<usize>| (g(f + 1, j) - g(f - 1, j)).length() / (2.0 * dt);
    let mut acc = vec![0.0f32; GEOMETRIC_DIM];
    for f in 1..frames - 1 {
        let root = g(f, Some(0));
        let (ls, rs) = (g(f, r.l_shoulder), g(f, r.r_shoulder));
        let (lh, rh) = (g(f, r.l_hand), g(f, r.r_hand));
        let (lhip, rhip) = (g(f, r.l_hip), g(f, r.r_hip));
        let (la, ra) = (g(f, r.l_ankle), g(f, r.r_ankle));
        let head = g(f, r.head);
        let neck = g(f, r.neck);
        // The body's frame: lateral from right to left shoulder, forward = lateral x up.
        let lateral = (ls - rs).normalize_or_zero();
        let forward = lateral.cross(Vec3::Y).normalize_or_zero() * -1.0;
        let shoulder_w = (ls - rs).length().max(1e-3);
        let hip_w = (lhip - rhip).length().max(1e-3);
        let floor = la.y.min(ra.y);
        let rel = [
            lh.y > head.y,
            rh.y > head.y,
            lh.y > neck.y,
            rh.y > neck.y,
            (lh - neck).dot(forward) > 0.5 * shoulder_w,
            (rh - neck).dot(forward) > 0.5 * shoulder_w,
            (la - ra).dot(forward) > 0.5 * hip_w,
            (ra - la).dot(forward) > 0.5 * hip_w,
            la.y - floor > 0.1,
            ra.y - floor > 0.1,
            (lh - rh).length() > 2.0 * shoulder_w,
            (la - ra).length() > 2.0 * hip_w,
            angle_deg(lhip, g(f, r.l_knee), la) < 120.0,
            angle_deg(rhip, g(f, r.r_knee), ra) < 120.0,
            angle_deg(ls, g(f, r.l_elbow), lh) < 110.0,
            angle_deg(rs, g(f, r.r_elbow), rh) < 110.0,
            speed(f, r.l_hand) > 1.8,
            speed(f, r.r_hand) > 1.8,
            speed(f, r.l_ankle) > 1.8,
            speed(f, r.r_ankle) > 1.8,
            speed(f, Some(0)) > 1.0,
            (head - root).normalize_or_zero().dot(Vec3::Y) < 0.9,
        ];
        for (a, &b) in acc.iter_mut().zip(rel.iter()) {
            if b {
                *a += 1.0;
            }
        }
    }
    let n = (frames - 2) as f32;
    Some(acc.into_iter().map(|v| v / n).collect())
}
