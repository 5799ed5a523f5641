#!/usr/bin/env python3
"""Taste: the arms held at shoulder height (a body shape; not monotone). Utility: minus the mean
height difference between each wrist and its shoulder over the window.

  scripts/tastes/hands_at_shoulders.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/hands-at-shoulders.csv
"""
import statistics

import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, ["lHand", "rHand", "lShldr", "rShldr"]):
    for s in bvh_fk.windows(frames, a.window, a.step):
        d = [0.5 * (abs(p["lHand"][f][1] - p["lShldr"][f][1]) + abs(p["rHand"][f][1] - p["rShldr"][f][1])) for f in range(s, s + a.window)]
        rows.append([name, s, -statistics.fmean(d)])
bvh_fk.write("hands-at-shoulders", a, rows)
