#!/usr/bin/env python3
"""Taste: a low centre, knees bent (a body shape; monotone). Utility: minus the window's mean
hip height over the file's own highest hip height (the dancer's standing height).

  scripts/tastes/low_center.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/low-center.csv
"""
import statistics

import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, ["hip"]):
    top = max(q[1] for q in p["hip"]) or 1.0
    for s in bvh_fk.windows(frames, a.window, a.step):
        rows.append([name, s, -statistics.fmean(p["hip"][f][1] for f in range(s, s + a.window)) / top])
bvh_fk.write("low-center", a, rows)
