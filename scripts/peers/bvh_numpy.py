"""A small BVH reader with vectorised forward kinematics (numpy + scipy).

Used by the EDGE-style renderer (which, like EDGE, draws precomputed joint positions) and as an
independent cross-check of bvhio's world positions. Position channels replace the joint's offset,
as bvhio reads them (the root offset of the CMU files is zero, so both readings agree there).
"""

import gzip
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list = field(default_factory=list)
    end_site: np.ndarray | None = None


@dataclass
class Bvh:
    joints: list
    frame_time_s: float
    motion: np.ndarray  # (frames, channels), as written: file units and degrees


def read_text(path):
    """The file's text; `.gz` files are decompressed."""
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as f:
        return f.read()


def parse(text):
    """Parses BVH text into joints (depth-first order, as in the file) and the motion matrix."""
    head, _, motion_text = text.partition("MOTION")
    tokens = head.split()
    joints, stack, i = [], [], 0
    in_end_site = False
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            parent = stack[-1] if stack else -1
            joints.append(Joint(tokens[i + 1], parent, np.zeros(3)))
            i += 2
        elif tok == "End":  # "End Site"
            in_end_site = True
            i += 2
        elif tok == "{":
            if not in_end_site:
                stack.append(len(joints) - 1)
            i += 1
        elif tok == "}":
            if in_end_site:
                in_end_site = False
            else:
                stack.pop()
            i += 1
        elif tok == "OFFSET":
            value = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            if in_end_site:
                joints[stack[-1]].end_site = value
            else:
                joints[-1].offset = value
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            joints[-1].channels = tokens[i + 2 : i + 2 + n]
            i += 2 + n
        else:  # HIERARCHY
            i += 1
    lines = motion_text.strip().split("\n")
    frames = int(lines[0].split(":")[1])
    frame_time_s = float(lines[1].split(":")[1])
    width = sum(len(j.channels) for j in joints)
    values = np.array(" ".join(lines[2 : 2 + frames]).split(), dtype=np.float64)
    return Bvh(joints, frame_time_s, values.reshape(frames, width))


def load(path):
    return parse(read_text(path))


def forward_kinematics(bvh, frames=None, with_end_sites=False):
    """World positions (frames, joints, 3) in file units; optionally also the end sites
    (frames, joints, 3), NaN where a joint has none. `frames` selects rows of the motion."""
    motion = bvh.motion if frames is None else bvh.motion[frames]
    n = motion.shape[0]
    positions = np.empty((n, len(bvh.joints), 3))
    rotations = np.empty((n, len(bvh.joints), 3, 3))
    ends = np.full((n, len(bvh.joints), 3), np.nan)
    column = 0
    for j, joint in enumerate(bvh.joints):
        local_t = np.broadcast_to(joint.offset, (n, 3)).copy()
        order, angle_cols = "", []
        for c, name in enumerate(joint.channels):
            axis = "XYZ".index(name[0].upper())
            if name.lower().endswith("position"):
                local_t[:, axis] = motion[:, column + c]
            else:
                order += name[0].upper()
                angle_cols.append(column + c)
        column += len(joint.channels)
        # Upper-case axes: intrinsic rotations, applied in the order the channels are written.
        local_r = Rotation.from_euler(order, motion[:, angle_cols], degrees=True).as_matrix() if order else np.broadcast_to(np.eye(3), (n, 3, 3))
        if joint.parent < 0:
            positions[:, j] = local_t
            rotations[:, j] = local_r
        else:
            parent_r = rotations[:, joint.parent]
            positions[:, j] = positions[:, joint.parent] + np.einsum("fij,fj->fi", parent_r, local_t)
            rotations[:, j] = parent_r @ local_r
        if with_end_sites and joint.end_site is not None:
            ends[:, j] = positions[:, j] + np.einsum("fij,j->fi", rotations[:, j], joint.end_site)
    return (positions, ends) if with_end_sites else positions
