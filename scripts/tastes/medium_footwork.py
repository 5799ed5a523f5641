#!/usr/bin/env python3
"""Taste: footwork neither slow nor fast (timing; not monotone). Utility: minus the distance of
the window's mean horizontal ankle speed from its median over every window of every file.

  scripts/tastes/medium_footwork.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/medium-footwork.csv
"""
import statistics

import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, ["lFoot", "rFoot"]):
    for s in bvh_fk.windows(frames, a.window, a.step):
        sp = [0.5 * (bvh_fk.horizontal(p["lFoot"][f + 1], p["lFoot"][f]) + bvh_fk.horizontal(p["rFoot"][f + 1], p["rFoot"][f])) for f in range(s, s + a.window - 1)]
        rows.append([name, s, statistics.fmean(sp)])
bvh_fk.inside(rows, 0.5)
bvh_fk.write("medium-footwork", a, rows)
