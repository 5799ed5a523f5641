"""Shared by the taste scripts: a small BVH reader and forward kinematics (Python's standard
library only; nothing of choreo's features, beats or segments), and the CSV every taste writes.

A taste script computes a utility for every window of every take from raw joint positions and
writes `file,start_frame,utility` rows, one every `--step` frames, each describing the
`--window` frames from its start (84 frames is about 4 counts of salsa at 60 fps). choreo
matches each of its segments to the row of its take nearest its first frame, within half a
count (`kind = "table"` users), so the rows need no knowledge of the segments.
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



CMU = {"lHand": "lHand", "rHand": "rHand", "lShldr": "lShldr", "rShldr": "rShldr", "lFoot": "lFoot", "rFoot": "rFoot", "hip": "hip", "head": "head"}


def arguments(doc):
    """The options every taste script takes."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--window", type=int, default=84)
    ap.add_argument("--step", type=int, default=6)
    ap.add_argument("files", nargs="+")
    return ap


def takes(files, names):
    """Per file (sorted by name): its base name, frame count and the named joints' positions."""
    for path in sorted(files):
        joints, frames, stride, values = parse_bvh(read_text(path))
        index = {jt["name"]: k for k, jt in enumerate(joints) if jt["name"]}
        missing = [n for n in names if n not in index]
        if missing:
            sys.exit(f"{path}: no joint named {', '.join(missing)}")
        p = positions(joints, frames, stride, values, [index[n] for n in names])
        yield os.path.basename(path), frames, {n: p[index[n]] for n in names}


def windows(frames, window, step):
    return range(0, max(frames - window, 0) + 1, step)


def inside(rows, share):
    """Makes a taste non-monotone: minus the distance from the value at quantile `share` of
    every row (the best lies inside the range, not at an edge)."""
    values = sorted(r[2] for r in rows)
    at = share * (len(values) - 1)  # the quantile, interpolated (share 0.5: the median)
    lo, hi = math.floor(at), math.ceil(at)
    target = values[lo] + (values[hi] - values[lo]) * (at - lo)
    for r in rows:
        r[2] = -abs(r[2] - target)


def write(name, a, rows, out=sys.stdout):
    script = os.path.basename(sys.argv[0])
    out.write(f"# {name}: made by scripts/tastes/{script} --window {a.window} --step {a.step} from raw BVH positions\n")
    out.write("file,start_frame,utility\n")
    for f, s, u in rows:
        out.write(f"{f},{s},{u:.6g}\n")


def horizontal(a, b):
    return math.hypot(a[0] - b[0], a[2] - b[2])
