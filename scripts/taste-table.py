#!/usr/bin/env python3
"""A taste computed outside choreo: a utility for every window of every take, from raw BVH.

Reads each BVH file (plain or .gz) with its own small parser and forward kinematics (Python's
standard library only; nothing of choreo's features, beats or segments), and writes a CSV with
the columns file,start_frame,utility that a user `kind = "table"` reads. A row is written every
`--step` frames; its utility describes the `--window` frames from that start (84 frames is
about 4 counts of salsa at 60 fps). choreo matches each of its segments to the row of its take
nearest its first frame, within half a count, so the rows need no knowledge of the segments.

Tastes (both non-monotone: the best lies inside the range, not at an edge):
  hands-at-shoulders  minus the mean height difference between each wrist and its shoulder
                      (a choreographer who wants the arms held at shoulder height);
  medium-footwork     minus the distance of the window's mean horizontal ankle speed from the
                      median over every window of every file (footwork neither slow nor fast).

  scripts/taste-table.py --taste hands-at-shoulders ../shared/data/motion/cmu-salsa/*.bvh \
      > data/tastes/hands-at-shoulders.csv

Joint names default to the CMU salsa skeleton's (lHand, rHand, lShldr, rShldr, lFoot, rFoot);
change them with --joints.
"""

import argparse
import gzip
import math
import os
import statistics
import sys


def read_text(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        return f.read()


def parse_bvh(text):
    """Joints (name, parent, offset, channels) and the frames' channel values."""
    tokens = text.split()
    i = 0
    joints = []
    stack = []
    channels_total = 0
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tokens[i + 1], "parent": stack[-1] if stack else -1, "offset": (0.0, 0.0, 0.0), "channels": [], "first": 0})
            i += 2
        elif t == "End":
            joints.append({"name": None, "parent": stack[-1], "offset": (0.0, 0.0, 0.0), "channels": [], "first": 0})
            i += 2
        elif t == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = tuple(float(x) for x in tokens[i + 1:i + 4])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]]["channels"] = tokens[i + 2:i + 2 + n]
            joints[stack[-1]]["first"] = channels_total
            channels_total += n
            i += 2 + n
        else:
            i += 1
    frames = int(tokens[i + 2])
    i += 6  # MOTION Frames: N Frame Time: t
    values = [float(x) for x in tokens[i:i + frames * channels_total]]
    return joints, frames, channels_total, values


def rot(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        return ((1, 0, 0), (0, c, -s), (0, s, c))
    if axis == "Y":
        return ((c, 0, s), (0, 1, 0), (-s, 0, c))
    return ((c, -s, 0), (s, c, 0), (0, 0, 1))


def mul(a, b):
    return tuple(tuple(sum(a[r][k] * b[k][c] for k in range(3)) for c in range(3)) for r in range(3))


def apply(m, v):
    return tuple(sum(m[r][k] * v[k] for k in range(3)) for r in range(3))


def positions(joints, frames, stride, values, wanted):
    """World positions of the wanted joints (by index) for every frame."""
    need = set()
    for j in wanted:
        while j >= 0:
            need.add(j)
            j = joints[j]["parent"]
    order = sorted(need)
    out = {j: [] for j in wanted}
    for f in range(frames):
        row = values[f * stride:(f + 1) * stride]
        glob = {}
        for j in order:
            jt = joints[j]
            pos = list(jt["offset"])
            r = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
            for k, ch in enumerate(jt["channels"]):
                v = row[jt["first"] + k]
                if ch.endswith("position"):
                    pos["XYZ".index(ch[0])] += v
                else:
                    r = mul(r, rot(ch[0], v))
            p = jt["parent"]
            if p < 0:
                glob[j] = (r, tuple(pos))
            else:
                pr, pp = glob[p]
                d = apply(pr, pos)
                glob[j] = (mul(pr, r), (pp[0] + d[0], pp[1] + d[1], pp[2] + d[2]))
            if j in out:
                out[j].append(glob[j][1])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--taste", required=True, choices=["hands-at-shoulders", "medium-footwork"])
    ap.add_argument("--window", type=int, default=84)
    ap.add_argument("--step", type=int, default=6)
    ap.add_argument("--joints", default="lHand,rHand,lShldr,rShldr,lFoot,rFoot")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    names = a.joints.split(",")
    rows = []
    for path in sorted(a.files):
        joints, frames, stride, values = parse_bvh(read_text(path))
        index = {jt["name"]: k for k, jt in enumerate(joints) if jt["name"]}
        missing = [n for n in names if n not in index]
        if missing:
            sys.exit(f"{path}: no joint named {', '.join(missing)}")
        lw, rw, ls, rs, lf, rf = (index[n] for n in names)
        p = positions(joints, frames, stride, values, [lw, rw, ls, rs, lf, rf])
        for start in range(0, max(frames - a.window, 0) + 1, a.step):
            w = range(start, start + a.window)
            if a.taste == "hands-at-shoulders":
                d = [0.5 * (abs(p[lw][f][1] - p[ls][f][1]) + abs(p[rw][f][1] - p[rs][f][1])) for f in w]
                rows.append([os.path.basename(path), start, -statistics.fmean(d)])
            else:
                sp = [0.5 * (math.hypot(p[lf][f + 1][0] - p[lf][f][0], p[lf][f + 1][2] - p[lf][f][2]) + math.hypot(p[rf][f + 1][0] - p[rf][f][0], p[rf][f + 1][2] - p[rf][f][2])) for f in range(start, start + a.window - 1)]
                rows.append([os.path.basename(path), start, statistics.fmean(sp)])
    if a.taste == "medium-footwork":
        mid = statistics.median(r[2] for r in rows)
        for r in rows:
            r[2] = -abs(r[2] - mid)
    out = sys.stdout
    out.write(f"# {a.taste}: made by scripts/taste-table.py --window {a.window} --step {a.step} from raw BVH positions\n")
    out.write("file,start_frame,utility\n")
    for f, s, u in rows:
        out.write(f"{f},{s},{u:.6g}\n")


if __name__ == "__main__":
    main()
