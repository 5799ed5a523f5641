#!/usr/bin/env python3
"""Taste: the couple close, but not on top of each other (relation to the partner; not
monotone). Utility: minus the distance of the window's mean horizontal distance between this
dancer's hip and the partner's from its 30th percentile over every window of every file. The
partner of 60_NN is 61_NN and the other way round (CMU subjects 60 and 61 dance together);
a take whose partner is missing gets no rows.

  scripts/tastes/close_to_partner.py ../shared/data/motion/cmu-salsa/*.bvh > data/tastes/close-to-partner.csv
"""
import os
import statistics

import bvh_fk

a = bvh_fk.arguments(__doc__).parse_args()
hips = {name: (frames, p["hip"]) for name, frames, p in bvh_fk.takes(a.files, ["hip"])}
rows = []
for name, (frames, hip) in sorted(hips.items()):
    other = ("61" + name[2:]) if name.startswith("60") else ("60" + name[2:])
    if other not in hips:
        continue
    _, partner = hips[other]
    n = min(frames, len(partner))
    for s in bvh_fk.windows(n, a.window, a.step):
        rows.append([name, s, statistics.fmean(bvh_fk.horizontal(hip[f], partner[f]) for f in range(s, s + a.window))])
bvh_fk.inside(rows, 0.3)
bvh_fk.write("close-to-partner", a, rows)
