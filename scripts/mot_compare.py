#!/usr/bin/env python3
"""Side-by-side MOT15 comparison: ultralytics' BOTSORT and BYTETracker, fed the same det.txt (no
images, so no GMC and no ReID), next to `sitetwin track`, all scored by py-motmetrics 1.4.

    python mot_compare.py --sitetwin PATH/TO/sitetwin [--data DIR] [--out DIR]

Prints per-sequence and overall MOTA / IDF1 / IDSW, and the update() throughput of each tracker
(ultralytics: time inside tracker.update(); sitetwin: time inside Tracker::update() as the CLI
reports it), plus the speed ratio. Run through scripts/mot_compare.sh.
"""
import argparse
import configparser
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import motmetrics as mm

from mot_eval import accumulate

HERE = Path(__file__).resolve().parent


class Dets:
    """The minimal Results-like object ultralytics' trackers read: conf, cls, xywh, xyxy, masks."""

    def __init__(self, rows):
        self.rows = rows.reshape(-1, 5)  # x, y, w, h, score

    @property
    def conf(self):
        return self.rows[:, 4]

    @property
    def cls(self):
        return np.zeros(len(self.rows))

    @property
    def xywh(self):
        r = self.rows
        return np.stack([r[:, 0] + r[:, 2] / 2, r[:, 1] + r[:, 3] / 2, r[:, 2], r[:, 3]], axis=1)

    @property
    def xyxy(self):
        r = self.rows
        return np.stack([r[:, 0], r[:, 1], r[:, 0] + r[:, 2], r[:, 1] + r[:, 3]], axis=1)

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, m):
        return Dets(self.rows[m])


def ultralytics_trackers(fps=30.0):
    """The reference trackers. The lost buffer is given as BoT-SORT/ByteTrack publish it,
    int(fps / 30 * 30): ultralytics up to early 8.4 scaled it by frame rate, later 8.4 releases
    dropped the scaling; the reference figures of issue 5 were made with the scaling."""
    from ultralytics.trackers.bot_sort import BOTSORT
    from ultralytics.trackers.byte_tracker import BYTETracker

    base = dict(track_low_thresh=0.1, track_buffer=int(fps / 30.0 * 30), match_thresh=0.8, fuse_score=True)
    paper = dict(base, track_high_thresh=0.6, new_track_thresh=0.7)
    bot_extra = dict(gmc_method="none", proximity_thresh=0.5, with_reid=False, model="auto")
    return [
        ("ultra BoT-SORT paper", lambda: BOTSORT(SimpleNamespace(**paper, **bot_extra, appearance_thresh=0.75))),
        ("ultra BoT-SORT yaml", lambda: BOTSORT(SimpleNamespace(**dict(base, track_high_thresh=0.25, new_track_thresh=0.25), **bot_extra, appearance_thresh=0.8))),
        ("ultra ByteTrack paper", lambda: BYTETracker(SimpleNamespace(**paper))),
    ]


def run_ultra(make, det, n_frames, out_path):
    tracker = make()
    lines = []
    t = 0.0
    for f in range(1, n_frames + 1):
        rows = det[det[:, 0] == f][:, [2, 3, 4, 5, 6]] if len(det) else np.zeros((0, 5))
        d = Dets(rows)
        t0 = time.perf_counter()
        out = tracker.update(d, None)
        t += time.perf_counter() - t0
        for o in out:
            x1, y1, x2, y2, tid, score = o[:6]
            lines.append(f"{f},{int(tid)},{x1:.3f},{y1:.3f},{x2 - x1:.3f},{y2 - y1:.3f},{score:.4f},-1,-1,-1\n")
    Path(out_path).write_text("".join(lines))
    return n_frames, t


def run_ours(binary, det_path, fps, preset, out_path, offline=False):
    cmd = [binary, "track", "--det", str(det_path), "--out", str(out_path), "--fps", str(fps), "--preset", preset]
    if offline:
        cmd.append("--offline")
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"sitetwin track failed: {p.stderr}")
    m = re.search(r"tracked (\d+) frames in ([0-9.]+) ms", p.stderr)
    return int(m.group(1)), float(m.group(2)) / 1e3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sitetwin", required=True)
    ap.add_argument("--data", default=os.environ.get("SITETWIN_SHARED_DATA", str(HERE.parent.parent / "shared" / "data")))
    ap.add_argument("--out", default="/tmp/sitetwin-mot-compare")
    args = ap.parse_args()
    root = Path(args.data) / "mot15"
    seqs = sorted(p.name for p in root.iterdir() if (p / "det.txt").exists())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trackers = [(n, ("ultra", i)) for i, (n, _) in enumerate(ultralytics_trackers())]
    trackers += [(f"sitetwin {p}", ("ours", p)) for p in ("paper", "ultralytics", "default")]
    trackers += [("sitetwin default offline", ("ours-offline", "default"))]
    mh = mm.metrics.create()
    speed = {}
    # Warm-up (imports, lazy initialisation, caches) so the first timed tracker is not penalised.
    warm = np.loadtxt(root / seqs[0] / "det.txt", delimiter=",", ndmin=2)
    for _, mk in ultralytics_trackers():
        run_ultra(mk, warm, int(warm[:, 0].max()), out / "warmup.txt")
    for name, (kind, spec) in trackers:
        accs, frames, secs = [], 0, 0.0
        for s in seqs:
            ini = configparser.ConfigParser()
            ini.read(root / s / "seqinfo.ini")
            fps = float(ini["Sequence"]["frameRate"])
            n = int(ini["Sequence"]["seqLength"])
            res = out / f"{re.sub('[^a-z0-9]+', '_', name.lower())}_{s}.txt"
            if kind == "ultra":
                det = np.loadtxt(root / s / "det.txt", delimiter=",", ndmin=2)
                nf, t = run_ultra(ultralytics_trackers(fps)[spec][1], det, n, res)
            else:
                nf, t = run_ours(args.sitetwin, root / s / "det.txt", fps, spec, res, offline=(kind == "ours-offline"))
            frames += nf
            secs += t
            accs.append(accumulate(str(root / s / "gt.txt"), str(res)))
        summary = mh.compute_many(accs, names=seqs, metrics=["mota", "idf1", "num_switches"], generate_overall=True)
        print(f"\n== {name} ==")
        for idx, row in summary.iterrows():
            print(f"{idx:<14} MOTA {100 * row['mota']:5.1f}  IDF1 {100 * row['idf1']:5.1f}  IDSW {int(row['num_switches']):4d}")
        speed[name] = frames / secs if secs > 0 else float("inf")
        print(f"update(): {frames} frames in {secs * 1e3:.1f} ms -> {speed[name]:.0f} frames/s")
    ref = speed.get("ultra BoT-SORT paper")
    if ref:
        print("\nspeed ratio vs ultralytics BoT-SORT (paper):")
        for n, v in speed.items():
            print(f"  {n:<26} {v:10.0f} frames/s  x{v / ref:8.1f}")


if __name__ == "__main__":
    main()
