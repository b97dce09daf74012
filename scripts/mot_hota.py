#!/usr/bin/env python3
"""HOTA of MOTChallenge results by TrackEval's own HOTA metric class.

    python mot_hota.py GT RES [GT RES ...]

Builds TrackEval's per-timestep data as its MOTChallenge 2D loader does for MOT15 (ground-truth rows
flagged 0 removed, no distractor preprocessing, ids relabelled contiguously, IoU on xywh boxes) and
prints one JSON object per pair: HOTA, DetA, AssA, LocA (alpha-averaged). Used by
tracking/tests/hota_vs_trackeval.rs; needs scripts/.venv-hota (scripts/mot_hota_venv.sh).
"""
import json
import sys

import numpy as np
from trackeval.datasets._base_dataset import _BaseDataset
from trackeval.metrics import HOTA


def load(path, is_gt):
    a = np.loadtxt(path, delimiter=",", ndmin=2)
    if is_gt:
        a = a[a[:, 6] != 0]
    return a


def data_for(gt_path, res_path):
    gt, tr = load(gt_path, True), load(res_path, False)
    frames = sorted(set(gt[:, 0].astype(int)) | set(tr[:, 0].astype(int)))
    gmap = {v: i for i, v in enumerate(sorted(set(gt[:, 1].astype(int))))}
    tmap = {v: i for i, v in enumerate(sorted(set(tr[:, 1].astype(int))))}
    d = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
    for f in frames:
        g, t = gt[gt[:, 0] == f], tr[tr[:, 0] == f]
        d["gt_ids"].append(np.array([gmap[int(i)] for i in g[:, 1]], dtype=int))
        d["tracker_ids"].append(np.array([tmap[int(i)] for i in t[:, 1]], dtype=int))
        d["similarity_scores"].append(_BaseDataset._calculate_box_ious(g[:, 2:6], t[:, 2:6], box_format="xywh"))
    d.update(num_gt_dets=len(gt), num_tracker_dets=len(tr), num_gt_ids=len(gmap), num_tracker_ids=len(tmap), num_timesteps=len(frames))
    return d


def main(argv):
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__, file=sys.stderr)
        return 2
    m = HOTA()
    for gt, res in zip(argv[0::2], argv[1::2]):
        r = m.eval_sequence(data_for(gt, res))
        print(json.dumps({k: float(np.mean(r[k])) for k in ("HOTA", "DetA", "AssA", "LocA")}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
