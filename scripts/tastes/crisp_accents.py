#!/usr/bin/env python3
"""Taste: movement with accents, neither flowing evenly nor jerky (timing within the count; not
monotone). Utility: minus the distance of the window's peakedness of the limbs' speed (the
90th percentile of the summed wrist and ankle speed over its median) from its median over
every window of every file.

  scripts/tastes/crisp_accents.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/crisp-accents.csv
"""
import math
import statistics

import bvh_fk

LIMBS = ["lHand", "rHand", "lFoot", "rFoot"]
a = bvh_fk.arguments(__doc__).parse_args()
rows = []
for name, frames, p in bvh_fk.takes(a.files, LIMBS):
    speed = [sum(math.dist(p[j][f + 1], p[j][f]) for j in LIMBS) for f in range(frames - 1)]
    for s in bvh_fk.windows(frames, a.window, a.step):
        w = sorted(speed[s:s + a.window - 1])
        mid = w[len(w) // 2]
        rows.append([name, s, w[int(0.9 * (len(w) - 1))] / mid if mid > 0 else 1.0])
bvh_fk.inside(rows, 0.5)
bvh_fk.write("crisp-accents", a, rows)
