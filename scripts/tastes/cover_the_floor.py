#!/usr/bin/env python3
"""Taste: dancing that covers the floor (use of space; monotone). Utility: the area of the
bounding box of the hip's horizontal path over the window.

  scripts/tastes/cover_the_floor.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/cover-the-floor.csv
"""
import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, ["hip"]):
    for s in bvh_fk.windows(frames, a.window, a.step):
        xs = [p["hip"][f][0] for f in range(s, s + a.window)]
        zs = [p["hip"][f][2] for f in range(s, s + a.window)]
        rows.append([name, s, (max(xs) - min(xs)) * (max(zs) - min(zs))])
bvh_fk.write("cover-the-floor", a, rows)
