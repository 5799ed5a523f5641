"""fairmotion's motion graph over a few BVH takes, timed phase by phase; prints JSON.

What fairmotion's own `tasks/motion_graph/main.py` does, with its default weights and threshold:
load the BVH files, add velocities, build the graph (1.5 s nodes, 0.5 s blends, pairwise
pose/root/end-effector/trajectory distances), keep the largest strongly connected component, then
walk it at random (visit-count weighted) to make a motion of the requested length, blending at
each junction. Two changes, both stated in the report: the takes' frame rate is set to the rate
they were captured at (the files claim 120 fps), and the 0.0.4 release's typo `Joint.child_joint`
(for `child_joints`, in `Skeleton.num_end_effectors`, which the graph calls) is aliased so the
graph can be built at all.

Run: python fairmotion_peer.py --fps 60 --length 60 --workers 2 A.bvh B.bvh ...
"""

import argparse
import json
import os
import random
import time

import numpy as np


def patch_release_bugs():
    """Aliases the attribute that fairmotion 0.0.4 misspells (see the module doc)."""
    from fairmotion.core import motion

    if not hasattr(motion.Joint, "child_joint"):
        motion.Joint.child_joint = property(lambda self: self.child_joints)


def run(files, fps, length_s, workers):
    from fairmotion.core import velocity
    from fairmotion.data import bvh
    from fairmotion.tasks.motion_graph import motion_graph

    patch_release_bugs()
    random.seed(0)
    np.random.seed(0)
    y_up, z_face = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    timings = {}

    t = time.perf_counter()
    motions = [bvh.load(f, v_up_skel=y_up, v_face_skel=z_face, v_up_env=y_up) for f in files]
    for m in motions:
        m.fps, m.fps_inv = fps, 1.0 / fps
    timings["load"] = time.perf_counter() - t

    t = time.perf_counter()
    skel = motions[0].skel
    for m in motions:
        m.set_skeleton(skel)
    with_velocity = [velocity.MotionWithVelocity.from_motion(m) for m in motions]
    timings["velocity"] = time.perf_counter() - t

    t = time.perf_counter()
    graph = motion_graph.MotionGraph(motions=with_velocity, motion_files=files, skel=skel, fps=fps, base_length=1.5, blend_length=0.5)
    graph.construct(
        w_joints=None, w_joint_pos=8.0, w_joint_vel=2.0, w_root_pos=0.5, w_root_vel=1.5,
        w_ee_pos=3.0, w_ee_vel=1.0, w_trajectory=1.0, diff_threshold=5.0, num_workers=workers,
    )
    nodes, edges = graph.graph.number_of_nodes(), graph.graph.number_of_edges()
    graph.reduce(method="scc")
    timings["construct"] = time.perf_counter() - t

    t = time.perf_counter()
    graph.clear_visit_info()
    motion, _ = graph.create_random_motion(length=length_s, start_node=0)
    timings["walk"] = time.perf_counter() - t

    return {
        "timings_s": timings,
        "frames_in": [m.num_frames() for m in motions],
        "nodes": nodes,
        "edges": edges,
        "nodes_kept": graph.graph.number_of_nodes(),
        "motion_frames": motion.num_frames(),
        "motion_s": motion.num_frames() / fps,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--fps", type=float, default=60.0, help="the takes' real frame rate")
    ap.add_argument("--length", type=float, required=True, help="seconds of motion to walk")
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    print(json.dumps(run(args.files, args.fps, args.length, args.workers)))


if __name__ == "__main__":
    main()
