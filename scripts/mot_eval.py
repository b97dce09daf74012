#!/usr/bin/env python3
"""Scores MOTChallenge results with py-motmetrics 1.4, as MOTChallenge's own evaluation does.

    python mot_eval.py GT RES [GT RES ...]

Prints one JSON object per GT/RES pair on stdout (one line each). Ground truth is loaded with
`min_confidence=1` (rows flagged 0 are ignored), pairs need IoU >= 0.5. Used by the Rust
cross-check test (tracking/tests/eval_mot_vs_motmetrics.rs) and by mot_compare.py.
"""
import json
import sys

import motmetrics as mm

METRICS = [
    "num_frames", "num_objects", "num_predictions", "num_unique_objects", "num_matches",
    "num_switches", "num_false_positives", "num_misses", "mostly_tracked", "partially_tracked",
    "mostly_lost", "mota", "motp", "idf1", "idp", "idr", "idtp",
]


def accumulate(gt_path, res_path):
    gt = mm.io.loadtxt(gt_path, fmt="mot15-2D", min_confidence=1)
    res = mm.io.loadtxt(res_path, fmt="mot15-2D")
    return mm.utils.compare_to_groundtruth(gt, res, "iou", distth=0.5)


def score(gt_path, res_path):
    acc = accumulate(gt_path, res_path)
    mh = mm.metrics.create()
    s = mh.compute(acc, metrics=METRICS, name="seq")
    return {k: float(s[k].iloc[0]) for k in METRICS}


def main(argv):
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__, file=sys.stderr)
        return 2
    for gt, res in zip(argv[0::2], argv[1::2]):
        print(json.dumps(score(gt, res)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
