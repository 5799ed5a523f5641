//! The joint map: which joint of a skeleton plays each part the measures and the renderer name
//! (root, hips, knees, ankles, toes, shoulders, elbows, wrists...). It belongs to the motion stage
//! because a dataset's manifest sets it and the stored database keeps it.
//!
//! A name in the map is a joint name, or `NAME.end` for the end site below joint `NAME` (the
//! CMU salsa skeleton has no toe joint: its toes are the end site under `lFoot`). Each part
//! lists candidates; the first the skeleton has is used. The defaults cover the CMU "Daz"
//! conversion (the shipped salsa data), the CMU originals, Mixamo and SMPL-style names; a
//! dataset manifest's `[joint_map]` overrides them for its files.

use serde::{Deserialize, Serialize};

use super::skeleton::Skeleton;

/// Candidate names of each part (`[metrics.joint_map]`, or a manifest's `[joint_map]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointMap {
    pub root: Vec<String>,
    /// The lower spine (SMPL's "belly", spine1).
    pub belly: Vec<String>,
    /// The upper spine (SMPL's "chest", spine3).
    pub chest: Vec<String>,
    pub neck: Vec<String>,
    pub head: Vec<String>,
    pub l_shoulder: Vec<String>,
    pub r_shoulder: Vec<String>,
    pub l_elbow: Vec<String>,
    pub r_elbow: Vec<String>,
    pub l_wrist: Vec<String>,
    pub r_wrist: Vec<String>,
    pub l_hip: Vec<String>,
    pub r_hip: Vec<String>,
    pub l_knee: Vec<String>,
    pub r_knee: Vec<String>,
    pub l_ankle: Vec<String>,
    pub r_ankle: Vec<String>,
    /// The toes (a toe joint, or the end site under the foot).
    pub l_toe: Vec<String>,
    pub r_toe: Vec<String>,
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

impl Default for JointMap {
    fn default() -> Self {
        Self {
            root: names(&["hip", "Hips", "hips", "mixamorig:Hips", "Pelvis", "pelvis", "root"]),
            belly: names(&["abdomen", "Spine", "LowerBack", "mixamorig:Spine", "Spine1", "spine1"]),
            chest: names(&["chest", "Spine1", "Spine2", "mixamorig:Spine2", "Spine3", "spine3"]),
            neck: names(&["neck", "Neck", "Neck1", "mixamorig:Neck"]),
            head: names(&["head", "Head", "mixamorig:Head"]),
            l_shoulder: names(&["lShldr", "LeftArm", "mixamorig:LeftArm", "L_Shoulder", "left_shoulder"]),
            r_shoulder: names(&["rShldr", "RightArm", "mixamorig:RightArm", "R_Shoulder", "right_shoulder"]),
            l_elbow: names(&["lForeArm", "LeftForeArm", "mixamorig:LeftForeArm", "L_Elbow", "left_elbow"]),
            r_elbow: names(&["rForeArm", "RightForeArm", "mixamorig:RightForeArm", "R_Elbow", "right_elbow"]),
            l_wrist: names(&["lHand", "LeftHand", "mixamorig:LeftHand", "L_Wrist", "left_wrist"]),
            r_wrist: names(&["rHand", "RightHand", "mixamorig:RightHand", "R_Wrist", "right_wrist"]),
            l_hip: names(&["lThigh", "LeftUpLeg", "mixamorig:LeftUpLeg", "L_Hip", "left_hip"]),
            r_hip: names(&["rThigh", "RightUpLeg", "mixamorig:RightUpLeg", "R_Hip", "right_hip"]),
            l_knee: names(&["lShin", "LeftLeg", "mixamorig:LeftLeg", "L_Knee", "left_knee"]),
            r_knee: names(&["rShin", "RightLeg", "mixamorig:RightLeg", "R_Knee", "right_knee"]),
            l_ankle: names(&["lFoot", "LeftFoot", "mixamorig:LeftFoot", "L_Ankle", "left_ankle"]),
            r_ankle: names(&["rFoot", "RightFoot", "mixamorig:RightFoot", "R_Ankle", "right_ankle"]),
            l_toe: names(&[
                "lToe",
                "LeftToeBase",
                "LeftToe",
                "mixamorig:LeftToeBase",
                "L_Foot",
                "left_foot",
                "lFoot.end",
                "LeftFoot.end",
            ]),
            r_toe: names(&[
                "rToe",
                "RightToeBase",
                "RightToe",
                "mixamorig:RightToeBase",
                "R_Foot",
                "right_foot",
                "rFoot.end",
                "RightFoot.end",
            ]),
        }
    }
}

/// The parts the measures use, in this order (kinetic features follow it).
pub const PARTS: [&str; 19] = [
    "root",
    "belly",
    "chest",
    "neck",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
    "l_hip",
    "r_hip",
    "l_knee",
    "r_knee",
    "l_ankle",
    "r_ankle",
    "l_toe",
    "r_toe",
];

/// Point indices of every part in a [`Body`]'s points.
#[derive(Clone, Debug, PartialEq)]
pub struct Parts {
    pub root: usize,
    pub belly: usize,
    pub chest: usize,
    pub neck: usize,
    pub head: usize,
    pub l_shoulder: usize,
    pub r_shoulder: usize,
    pub l_elbow: usize,
    pub r_elbow: usize,
    pub l_wrist: usize,
    pub r_wrist: usize,
    pub l_hip: usize,
    pub r_hip: usize,
    pub l_knee: usize,
    pub r_knee: usize,
    pub l_ankle: usize,
    pub r_ankle: usize,
    pub l_toe: usize,
    pub r_toe: usize,
}

impl Parts {
    /// The parts as a [`Body`] holds them: point `i` is part `i` of [`PARTS`].
    pub fn in_order() -> Parts {
        Parts {
            root: 0,
            belly: 1,
            chest: 2,
            neck: 3,
            head: 4,
            l_shoulder: 5,
            r_shoulder: 6,
            l_elbow: 7,
            r_elbow: 8,
            l_wrist: 9,
            r_wrist: 10,
            l_hip: 11,
            r_hip: 12,
            l_knee: 13,
            r_knee: 14,
            l_ankle: 15,
            r_ankle: 16,
            l_toe: 17,
            r_toe: 18,
        }
    }

    /// The parts' point indices in [`PARTS`] order.
    pub fn all(&self) -> [usize; 19] {
        [
            self.root,
            self.belly,
            self.chest,
            self.neck,
            self.head,
            self.l_shoulder,
            self.r_shoulder,
            self.l_elbow,
            self.r_elbow,
            self.l_wrist,
            self.r_wrist,
            self.l_hip,
            self.r_hip,
            self.l_knee,
            self.r_knee,
            self.l_ankle,
            self.r_ankle,
            self.l_toe,
            self.r_toe,
        ]
    }
}

/// The names a skeleton's points go by: joint names, then `JOINT.end` for each end site.
pub fn point_names(skeleton: &Skeleton) -> Vec<String> {
    let mut v: Vec<String> = skeleton.joints.iter().map(|j| j.name.clone()).collect();
    v.extend(skeleton.joints.iter().filter(|j| j.end_site.is_some()).map(|j| format!("{}.end", j.name)));
    v
}

/// Which side of the body each point is on (`parents` as [`super::skeleton::point_parents`]
/// gives them): -1 for the left arm and leg (the left shoulder or hip of the map and every point
/// below it), 1 for the right, 0 for the rest; every point 0 where the map does not resolve.
pub fn point_sides(skeleton: &Skeleton, parents: &[Option<usize>], map: &JointMap) -> Vec<i8> {
    let mut side = vec![0i8; parents.len()];
    let Ok(parts) = map.resolve(skeleton) else { return side };
    for (j, s) in side.iter_mut().enumerate() {
        // Up the chain to the root (at most one step per point: no cycle can hold it).
        let mut p = Some(j);
        for _ in 0..parents.len() {
            let Some(q) = p else { break };
            if q == parts.l_shoulder || q == parts.l_hip {
                *s = -1;
                break;
            }
            if q == parts.r_shoulder || q == parts.r_hip {
                *s = 1;
                break;
            }
            p = parents.get(q).copied().flatten();
        }
    }
    side
}

impl JointMap {
    /// Resolves every part in a skeleton; the error names each part none of whose candidates
    /// the skeleton has.
    pub fn resolve(&self, skeleton: &Skeleton) -> Result<Parts, super::MotionError> {
        let points = point_names(skeleton);
        let mut missing = Vec::new();
        let mut find =
            |part: &str, cands: &[String]| match cands.iter().find_map(|c| points.iter().position(|p| p == c)) {
                Some(i) => i,
                None => {
                    missing.push(format!("{part} (tried {})", cands.join(", ")));
                    0
                }
            };
        let parts = Parts {
            root: find("root", &self.root),
            belly: find("belly", &self.belly),
            chest: find("chest", &self.chest),
            neck: find("neck", &self.neck),
            head: find("head", &self.head),
            l_shoulder: find("l_shoulder", &self.l_shoulder),
            r_shoulder: find("r_shoulder", &self.r_shoulder),
            l_elbow: find("l_elbow", &self.l_elbow),
            r_elbow: find("r_elbow", &self.r_elbow),
            l_wrist: find("l_wrist", &self.l_wrist),
            r_wrist: find("r_wrist", &self.r_wrist),
            l_hip: find("l_hip", &self.l_hip),
            r_hip: find("r_hip", &self.r_hip),
            l_knee: find("l_knee", &self.l_knee),
            r_knee: find("r_knee", &self.r_knee),
            l_ankle: find("l_ankle", &self.l_ankle),
            r_ankle: find("r_ankle", &self.r_ankle),
            l_toe: find("l_toe", &self.l_toe),
            r_toe: find("r_toe", &self.r_toe),
        };
        if missing.is_empty() { Ok(parts) } else { Err(super::MotionError::JointMap { missing }) }
    }
}

/// How a skeleton is drawn: the joint map (which points are the feet) and the joints hidden
/// (fingers, eyes: the motion settings' `zero_weight_joints` patterns). A database keeps the
/// one it was built with, and every dance assembled from it carries it to the renderer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    pub joint_map: JointMap,
    /// Glob patterns of joint names not drawn.
    pub hidden_joints: Vec<String>,
}

impl Default for Figure {
    fn default() -> Self {
        Figure {
            joint_map: JointMap::default(),
            hidden_joints: super::intensity::IntensitySettings::default().zero_weight_joints,
        }
    }
}
