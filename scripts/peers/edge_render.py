"""An EDGE-style skeleton renderer (after EDGE's `vis.py`, written anew for this comparison).

What EDGE does, and so what this does: precomputed joint positions (z up, metres), one matplotlib
3-D axes with a floor plane drawn by `plot_surface`, one `Line3D` per bone updated every frame,
four foot-contact markers (red when the foot is still), a `FuncAnimation` at 33 ms a frame saved
as a GIF (Pillow), then ffmpeg muxes the GIF with the music into an H.264/AAC MP4
(`-crf 26 -c:a aac -q:a 4 -shortest`). Two departures, both to match `choreo render`'s output:
the GIF is saved at exactly 30 fps and read back by ffmpeg at 30 fps (GIF delays are centiseconds,
so 33 ms would play at 33.3 fps), and the music is cut to the clip's length.

Run alone: python edge_render.py BVH MUSIC OUT.mp4 [--seconds 10 --fps 30 --size 640x360 ...]
"""

import argparse
import subprocess
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.animation as animation  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import cm  # noqa: E402

import bvh_numpy  # noqa: E402

FOOT_JOINTS = ("lFoot", "rFoot")  # ankles; their end sites are the toes (EDGE's joints 7, 8, 10, 11)
CONTACT_M_PER_FRAME = 0.01  # EDGE's threshold on foot speed, metres per frame
AXIS_RANGE_M = 3.0  # EDGE's fixed 3 m cube, no camera follow


def clip_positions(bvh, frame_time_s, trim, seconds, fps, height_m):
    """Joint and end-site positions of the clip, resampled to `fps`, z up, in metres, with the
    clip's mean root position over the origin (EDGE's camera is fixed) and the floor at z = 0."""
    times = np.arange(int(round(seconds * fps))) / fps
    rows = trim + np.round(times / frame_time_s).astype(int)
    rows = rows[rows < bvh.motion.shape[0]]
    joints, ends = bvh_numpy.forward_kinematics(bvh, rows, with_end_sites=True)
    rest = bvh_numpy.Bvh(bvh.joints, frame_time_s, np.zeros((1, bvh.motion.shape[1])))
    rest_joints, rest_ends = bvh_numpy.forward_kinematics(rest, with_end_sites=True)
    rest_y = np.concatenate([rest_joints[0, :, 1], rest_ends[0, :, 1][~np.isnan(rest_ends[0, :, 1])]])
    scale = height_m / (rest_y.max() - rest_y.min())

    def to_z_up(p):  # BVH y up -> EDGE z up: (x, y, z) -> (x, -z, y)
        return scale * np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)

    joints, ends = to_z_up(joints), to_z_up(ends)
    names = [j.name for j in bvh.joints]
    feet = [names.index(n) for n in FOOT_JOINTS]
    foot_points = np.concatenate([joints[:, feet], ends[:, feet]], axis=1)
    shift = np.array([joints[:, 0, 0].mean(), joints[:, 0, 1].mean(), np.nanmin(foot_points[..., 2])])
    return joints - shift, foot_points - shift


def render(bvh_path, music_path, out_path, frame_time_s, trim=0, seconds=10.0, fps=30, size=(640, 360), height_m=1.70):
    """Renders the clip to `out_path` (MP4 with the music). Returns the number of frames."""
    bvh = bvh_numpy.load(bvh_path)
    joints, feet = clip_positions(bvh, frame_time_s, trim, seconds, fps, height_m)
    bones = [(j, joint.parent) for j, joint in enumerate(bvh.joints) if joint.parent >= 0]
    speed = np.zeros(feet.shape[:2])
    speed[:-1] = np.linalg.norm(feet[1:] - feet[:-1], axis=-1)
    contact = speed < CONTACT_M_PER_FRAME

    dpi = 100
    fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    half = AXIS_RANGE_M / 2
    xx, yy = np.meshgrid(np.linspace(-half, half, 2), np.linspace(-half, half, 2))
    ax.plot_surface(xx, yy, np.zeros_like(xx), zorder=-11, cmap=cm.twilight)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(0.0, AXIS_RANGE_M)
    lines = [ax.plot([], [], [], zorder=10, linewidth=1.5)[0] for _ in bones]
    markers = [ax.scatter([], [], [], zorder=10, s=10) for _ in range(feet.shape[1])]

    def draw(frame):
        pose = joints[frame]
        for line, (j, p) in zip(lines, bones):
            seg = pose[[j, p]]
            line.set_data(seg[:, :2].T)
            line.set_3d_properties(seg[:, 2])
        for k, marker in enumerate(markers):
            marker._offsets3d = ([feet[frame, k, 0]], [feet[frame, k, 1]], [feet[frame, k, 2]])
            marker.set_facecolors(["r" if contact[frame, k] else "g"])
        return lines + markers

    frames = joints.shape[0]
    anim = animation.FuncAnimation(fig, draw, frames, interval=1000 // 30)
    with tempfile.TemporaryDirectory() as tmp:
        gif = Path(tmp) / "dance.gif"
        anim.save(str(gif), writer="pillow", fps=fps)
        plt.close(fig)
        subprocess.run(
            ["ffmpeg", "-loglevel", "error", "-y", "-r", str(fps), "-i", str(gif), "-t", f"{frames / fps:.3f}", "-i", str(music_path),
             "-shortest", "-c:v", "libx264", "-crf", "26", "-c:a", "aac", "-q:a", "4", str(out_path)],
            check=True,
        )
    return frames


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("bvh")
    ap.add_argument("music")
    ap.add_argument("out")
    ap.add_argument("--frame-time", type=float, default=1 / 60, help="seconds per BVH frame (the CMU salsa files: 1/60)")
    ap.add_argument("--trim", type=int, default=12)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--size", default="640x360")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    n = render(args.bvh, args.music, args.out, args.frame_time, args.trim, args.seconds, args.fps, (w, h))
    print(f"rendered {n} frames to {args.out}")


if __name__ == "__main__":
    main()
