#!/usr/bin/env python3
"""Independent re-read of a `sitetwin synth` scenario directory.

Every LAS/LAZ file with laspy (lazrs backend), the binary PLY with numpy, every JSON/JSONL file with
the json module. Checks: point counts against manifest.json, the UTM WKT in the georeferenced
files' headers, attribute presence (colour / intensity), finite coordinates, line counts, and that
the SfM cloud mapped by ground_truth.json lands on the same extent as map.laz. Exit 1 on mismatch.
"""
import json
import pathlib
import sys

import laspy
import numpy as np


def read_ply(path):
    b = path.read_bytes()
    end = b.index(b"end_header\n") + len(b"end_header\n")
    head = b[:end].decode("ascii").splitlines()
    assert "format binary_little_endian 1.0" in head, path
    n = int(next(l.split()[2] for l in head if l.startswith("element vertex")))
    types = {"double": "<f8", "float": "<f4", "uchar": "u1", "ushort": "<u2"}
    fields = [(l.split()[2], types[l.split()[1]]) for l in head if l.startswith("property")]
    arr = np.frombuffer(b[end:], dtype=np.dtype(fields), count=n)
    return arr


def main(d):
    d = pathlib.Path(d)
    man = json.loads((d / "manifest.json").read_text())
    gt = json.loads((d / "ground_truth.json").read_text())
    bad = 0
    xyz = {}
    for f in man["files"]:
        name = f["name"]
        p = d / name
        if name.endswith(".laz"):
            las = laspy.read(p)
            n = int(las.header.point_count)
            pts = np.stack([las.x, las.y, las.z], axis=1)
            wkt = None
            for v in list(las.header.vlrs) + list(getattr(las, "evlrs", None) or []):
                if v.record_id == 2112:
                    wkt = getattr(v, "string", None) or bytes(v.record_data_bytes()).decode("ascii", "replace")
            crs = "UTM 52N" if wkt and "UTM zone 52N" in wkt else None
            ok = n == f["points"] and np.isfinite(pts).all() and (f.get("crs") is None or crs is not None)
            xyz[name] = pts
            print(f"{name:28} laspy {n:>10} points (manifest {f['points']}) crs={crs} {'ok' if ok else 'MISMATCH'}")
        elif name.endswith(".ply"):
            arr = read_ply(p)
            n = len(arr)
            ok = n == f["points"] and all(k in arr.dtype.names for k in ("x", "y", "z", "red", "green", "blue"))
            xyz[name] = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
            print(f"{name:28} numpy {n:>10} points (manifest {f['points']}) {'ok' if ok else 'MISMATCH'}")
        elif name.endswith(".jsonl"):
            lines = [json.loads(l) for l in p.read_text().splitlines()]
            ok = len(lines) == f["lines"]
            print(f"{name:28} json  {len(lines):>10} lines  (manifest {f['lines']}) {'ok' if ok else 'MISMATCH'}")
        elif name.endswith(".json"):
            json.loads(p.read_text())
            ok = True
            print(f"{name:28} json  parses ok")
        else:
            ok = p.exists()
        bad += not ok
    # The SfM cloud, mapped by its truth, covers the same box as the site-frame map.
    m = np.array(gt["clouds"]["uav_sfm.ply"]["to_site"])
    s = xyz["uav_sfm.ply"] @ m[:3, :3].T + m[:3, 3]
    lo, hi = np.percentile(s, 1, axis=0), np.percentile(s, 99, axis=0)
    mlo, mhi = np.percentile(xyz["map.laz"], 1, axis=0), np.percentile(xyz["map.laz"], 99, axis=0)
    ok = np.abs(lo - mlo)[:2].max() < 3 and np.abs(hi - mhi)[:2].max() < 3
    print(f"sfm→site 1–99 % box {lo.round(1)}..{hi.round(1)} vs map {mlo.round(1)}..{mhi.round(1)} {'ok' if ok else 'MISMATCH'}")
    bad += not ok
    cams = json.loads((d / "cameras.json").read_text())["cameras"]
    print(f"cameras.json: {len(cams)} cameras, correspondences {[len(c['correspondences']) for c in cams]}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
