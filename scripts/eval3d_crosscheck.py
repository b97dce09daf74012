#!/usr/bin/env python3
"""Scores a fused-objects stream against truth with py-motmetrics 1.4 in 3D, the reference for
`sitetwin eval-3d`'s identity metrics (tracking/tests/metrics3d_vs_motmetrics.rs).

    python eval3d_crosscheck.py TRUTH.jsonl OBJECTS.jsonl GATE

Each objects line is compared with the truth line at the same t (the cross-check streams share
their ticks; interpolation is tested elsewhere). Distances are mm.distances.norm2squared_matrix
with max_d2 = GATE**2. Prints one JSON object on stdout.
"""
import json
import sys

import numpy as np
import motmetrics as mm

METRICS = [
    "num_frames", "num_objects", "num_predictions", "num_unique_objects", "num_matches",
    "num_switches", "num_false_positives", "num_misses", "num_fragmentations", "mostly_tracked",
    "partially_tracked", "mostly_lost", "mota", "idf1", "idp", "idr", "idtp",
]


def read(path):
    with open(path) as f:
        return [json.loads(l) for l in f if l.strip()]


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    truth = {round(l["t"], 6): l["objects"] for l in read(argv[0])}
    objects = read(argv[1])
    gate = float(argv[2])
    acc = mm.MOTAccumulator(auto_id=False)
    # motmetrics 1.4 stores ids as floats: intern the string ids, separately per side.
    gt_ids, hyp_ids = {}, {}
    intern = lambda table, key: table.setdefault(key, len(table))
    for k, line in enumerate(objects):
        gt = truth[round(line["t"], 6)]
        hyp = line["objects"]
        g = np.array([o["position"] for o in gt], dtype=float).reshape(-1, 3)
        h = np.array([o["position"] for o in hyp], dtype=float).reshape(-1, 3)
        d = mm.distances.norm2squared_matrix(g, h, max_d2=gate * gate)
        acc.update([intern(gt_ids, o["id"]) for o in gt], [intern(hyp_ids, o["id"]) for o in hyp], d, frameid=k)
    mh = mm.metrics.create()
    s = mh.compute(acc, metrics=METRICS, name="seq")
    print(json.dumps({k: float(s[k].iloc[0]) for k in METRICS}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
