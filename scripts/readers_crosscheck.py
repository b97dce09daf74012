#!/usr/bin/env python3
"""Compare sitetwin's readers (via the dump_summary example's JSON) with independent readers.

LAS/LAZ: laspy (lazrs backend). Hash: SHA-256 over the raw integer X, Y, Z of every point as
little-endian int64 triplets in file order -- the same definition dump_summary uses (it recovers
the integers from our f64 coordinates with the file's scale and offset).
PLY (binary little-endian float x y z, as the registration test pairs are): numpy. Hash over
round-half-away-from-zero(x / 0.001) as int64 triplets.
Exit status 1 on any mismatch.
"""
import argparse
import hashlib
import json
import pathlib
import subprocess
import sys

import laspy
import numpy as np


def laspy_ref(path):
    las = laspy.read(path)
    raw = np.stack([np.asarray(las.X), np.asarray(las.Y), np.asarray(las.Z)], axis=1).astype("<i8")
    xyz = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    return {
        "points": int(las.header.point_count),
        "min": xyz.min(axis=0).tolist(),
        "max": xyz.max(axis=0).tolist(),
        "sha256_quantised": hashlib.sha256(raw.tobytes()).hexdigest(),
        "reader": f"laspy {laspy.__version__}",
    }


def ply_ref(path):
    b = path.read_bytes()
    end = b.index(b"end_header\n") + len(b"end_header\n")
    head = b[:end].decode("ascii")
    assert "binary_little_endian" in head, path
    n = int(next(l.split()[2] for l in head.splitlines() if l.startswith("element vertex")))
    props = [l for l in head.splitlines() if l.startswith("property")]
    assert props == ["property float x", "property float y", "property float z"], (path, props)
    xyz = np.frombuffer(b, dtype="<f4", count=3 * n, offset=end).reshape(n, 3).astype(np.float64)
    q = xyz / 0.001
    q = (np.sign(q) * np.floor(np.abs(q) + 0.5)).astype("<i8")
    return {
        "points": n,
        "min": xyz.min(axis=0).tolist(),
        "max": xyz.max(axis=0).tolist(),
        "sha256_quantised": hashlib.sha256(q.tobytes()).hexdigest(),
        "reader": "numpy",
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dump", required=True)
    ap.add_argument("--data", required=True)
    a = ap.parse_args()
    data = pathlib.Path(a.data)
    files = sorted(data.glob("las/*.la[sz]")) + sorted(data.glob("registration/*/*.laz")) + sorted(data.glob("registration/*/*.ply"))
    if not files:
        print(f"no test data under {data}: nothing to compare")
        return 0
    out = subprocess.run([a.dump, *map(str, files)], capture_output=True, text=True)
    ours = {}
    for line in out.stdout.splitlines():
        d = json.loads(line)
        ours[d["path"]] = d
    bad = 0
    print(f"{'file':58} {'points':>8} {'bounds':>7} {'hash':>5}  reference")
    for f in files:
        o = ours.get(str(f), {"error": "missing"})
        r = ply_ref(f) if f.suffix == ".ply" else laspy_ref(f)
        if "error" in o:
            print(f"{str(f.relative_to(data)):58} ERROR {o['error']}")
            bad += 1
            continue
        same_n = o["points"] == r["points"]
        same_b = all(abs(x - y) <= 1e-9 * max(1.0, abs(y)) for x, y in zip(o["min"] + o["max"], r["min"] + r["max"]))
        same_h = o["sha256_quantised"] == r["sha256_quantised"]
        ok = lambda v: "ok" if v else "DIFF"
        print(f"{str(f.relative_to(data)):58} {ok(same_n):>8} {ok(same_b):>7} {ok(same_h):>5}  {r['reader']} ({r['points']} points)")
        bad += not (same_n and same_b and same_h)
    print(f"{len(files) - bad} passed, {bad} failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
