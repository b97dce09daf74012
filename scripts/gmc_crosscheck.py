#!/usr/bin/env python3
"""OpenCV's side of the camera-motion cross-check (tracking/tests/gmc_vs_opencv.rs).

For each case (two 8-bit PGM frames) this runs BoT-SORT's sparseOptFlow GMC as its authors wrote it
on top of OpenCV — resize to half (INTER_LINEAR), goodFeaturesToTrack (1000 corners, quality 0.01,
distance 1, block 3), calcOpticalFlowPyrLK (defaults: 21x21 window, 3 levels), estimateAffinePartial2D
(RANSAC, 3 px) — with the same 2 % border mask ours uses, and writes the intermediate images the Rust
test compares stage by stage: the half-size frame, its pyrDown levels, its cornerMinEigenVal map.

Usage: gmc_crosscheck.py CASES.json  (prints one JSON object, the results)
Run in the venv scripts/pnp_crosscheck.sh makes (OpenCV headless + NumPy).
"""
import json
import math
import os
import sys

import cv2
import numpy as np


def run_case(case, out_dir):
    prev = cv2.imread(case["prev"], cv2.IMREAD_GRAYSCALE)
    nxt = cv2.imread(case["next"], cv2.IMREAD_GRAYSCALE)
    if prev is None or nxt is None:
        raise SystemExit(f"cannot read {case['prev']} / {case['next']}")
    h, w = prev.shape
    f = case["downscale"]
    small_prev = cv2.resize(prev, (w // f, h // f))
    small_next = cv2.resize(nxt, (w // f, h // f))
    sh, sw = small_prev.shape
    mask = np.zeros_like(small_prev)
    bx, by = math.ceil(case["border"] * sw), math.ceil(case["border"] * sh)
    mask[by:sh - by, bx:sw - bx] = 255
    corners = cv2.goodFeaturesToTrack(small_prev, mask=mask, maxCorners=1000, qualityLevel=0.01,
                                      minDistance=1, blockSize=3, useHarrisDetector=False, k=0.04)
    tracked, status, _err = cv2.calcOpticalFlowPyrLK(small_prev, small_next, corners, None)
    good = status.ravel() == 1
    affine, inliers = cv2.estimateAffinePartial2D(corners[good], tracked[good], method=cv2.RANSAC,
                                                  ransacReprojThreshold=3.0)
    name = case["name"]
    files = {"small": os.path.join(out_dir, f"{name}-small.pgm"),
             "eig": os.path.join(out_dir, f"{name}-eig.f32"),
             "pyramid": []}
    cv2.imwrite(files["small"], small_prev)
    cv2.cornerMinEigenVal(small_prev, 3, ksize=3).astype("<f4").tofile(files["eig"])
    level = small_prev
    for k in range(1, 4):
        level = cv2.pyrDown(level)
        path = os.path.join(out_dir, f"{name}-pyr{k}.pgm")
        cv2.imwrite(path, level)
        files["pyramid"].append(path)
    return {
        "name": name,
        "files": files,
        "corners": corners.reshape(-1, 2).tolist(),
        "tracked": int(good.sum()),
        "inliers": int(inliers.sum()) if inliers is not None else 0,
        "affine_small": affine.tolist() if affine is not None else None,
    }


def main():
    with open(sys.argv[1]) as fh:
        spec = json.load(fh)
    results = [run_case(c, spec["out_dir"]) for c in spec["cases"]]
    print(json.dumps({"opencv": cv2.__version__, "results": results}))


if __name__ == "__main__":
    main()
