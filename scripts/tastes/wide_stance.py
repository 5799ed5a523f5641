#!/usr/bin/env python3
"""Taste: a stance a little wider than usual, not a split (a body shape; not monotone). Utility:
minus the distance of the window's mean horizontal distance between the ankles from its 75th
percentile over every window of every file.

  scripts/tastes/wide_stance.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/wide-stance.csv
"""
import statistics

import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, ["lFoot", "rFoot"]):
    for s in bvh_fk.windows(frames, a.window, a.step):
        rows.append([name, s, statistics.fmean(bvh_fk.horizontal(p["lFoot"][f], p["rFoot"][f]) for f in range(s, s + a.window))])
bvh_fk.inside(rows, 0.75)
bvh_fk.write("wide-stance", a, rows)
