"""Open3D 0.20 tutorial pipeline vs `sitetwin register` on the shared registration pairs.

Open3D side (its "global registration" tutorial): voxel_down_sample; normals (hybrid radius 2v,
30 nn); FPFH (radius 5v, 100 nn); RANSAC on feature matching with the mutual filter, distance 1.5v,
edge-length 0.9 + distance checkers, RANSACConvergenceCriteria(100000, 0.999); point-to-plane ICP on
the full clouds at 0.4v with target normals (radius 2v, 30 nn). Open3D ignores an initial guess in
its global stage, so for a perturbed start the source is moved by the start first and the start is
composed back in.

Our side: `sitetwin register SRC TGT --voxel v --json` (+ `--init`, `--prior-rot-deg 10.5
--prior-trans-m 5.5` for the perturbed start: a GPS-sized error of 10° yaw, 2° tilt, 5 m).
Loading is excluded on both sides. A status marked `*` came from our coarse-to-fine fallback. Stage groups compared: voxel, normals, fpfh, ransac (feature
matching + RANSAC), icp (full-cloud normals + ICP), total; our shared neighbour search counts
as fpfh.
"""
import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration


def load(path):
    if path.endswith(".ply"):
        return np.asarray(o3d.io.read_point_cloud(path).points, dtype=np.float64)
    import laspy

    las = laspy.read(path)
    return np.stack([las.x, las.y, las.z], axis=1).astype(np.float64)


def pose_error(gt, t, centroid):
    r = gt[:3, :3].T @ t[:3, :3]
    ang = np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))
    c = np.append(centroid, 1.0)
    return ang, float(np.linalg.norm((gt @ c)[:3] - (t @ c)[:3]))


def perturbed_start(gt, src, yaw, tilt, shift):
    c = (gt @ np.append(src.mean(axis=0), 1.0))[:3]
    cy, sy = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    ct, st = np.cos(np.radians(tilt)), np.sin(np.radians(tilt))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
    m = np.eye(4)
    m[:3, :3] = rz @ rx
    m[:3, 3] = c - m[:3, :3] @ c + np.asarray(shift)
    return m @ gt


def to_pcd(points):
    p = o3d.geometry.PointCloud()
    p.points = o3d.utility.Vector3dVector(points)
    return p


def open3d_pipeline(src_pts, tgt_pts, v):
    t = {}
    # Work about the target centroid: Open3D's KD-tree and SVD are fine in f64, but this keeps the
    # comparison about the same origin as ours.
    o = tgt_pts.mean(axis=0)
    src, tgt = to_pcd(src_pts - o), to_pcd(tgt_pts - o)
    s = time.perf_counter()
    sd, td = src.voxel_down_sample(v), tgt.voxel_down_sample(v)
    t["voxel"] = time.perf_counter() - s
    s = time.perf_counter()
    for d in (sd, td):
        d.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
    t["normals"] = time.perf_counter() - s
    s = time.perf_counter()
    fs = reg.compute_fpfh_feature(sd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))
    ft = reg.compute_fpfh_feature(td, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))
    t["fpfh"] = time.perf_counter() - s
    s = time.perf_counter()
    d = 1.5 * v
    ransac = reg.registration_ransac_based_on_feature_matching(
        sd, td, fs, ft, True, d, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
        reg.RANSACConvergenceCriteria(100000, 0.999))
    t["ransac"] = time.perf_counter() - s
    s = time.perf_counter()
    tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
    icp = reg.registration_icp(src, tgt, 0.4 * v, ransac.transformation, reg.TransformationEstimationPointToPlane())
    t["icp"] = time.perf_counter() - s
    t["total"] = sum(t.values())
    sh, back = np.eye(4), np.eye(4)
    sh[:3, 3], back[:3, 3] = -o, o
    return back @ icp.transformation @ sh, t


def ours(binary, src_path, tgt_path, v, init, prior):
    cmd = [binary, "register", src_path, tgt_path, "--voxel", str(v), "--json"]
    tmp = None
    if init is not None:
        tmp = tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False)
        tmp.write("\n".join(" ".join(repr(float(x)) for x in row) for row in init))
        tmp.close()
        cmd += ["--init", tmp.name]
    if prior:
        cmd += ["--prior-rot-deg", str(prior[0]), "--prior-trans-m", str(prior[1])]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if tmp:
        os.unlink(tmp.name)
    if p.returncode not in (0, 3):
        raise RuntimeError(f"sitetwin register failed ({p.returncode}): {p.stderr.strip()}")
    out = json.loads(p.stdout)
    # `neighbours` is the one search at the FPFH radius that our normals and FPFH share: counted with
    # fpfh, whose search it is (Open3D's normals do their own, smaller one).
    group = {"prepare": "voxel", "voxel": "voxel", "neighbours": "fpfh", "normals": "normals", "fpfh": "fpfh", "match": "ransac",
             "ransac": "ransac", "icp_normals": "icp", "icp": "icp", "evaluate": "icp"}
    t = {g: 0.0 for g in ("voxel", "normals", "fpfh", "ransac", "icp")}
    for s in out["stages"]:
        # A coarse-to-fine fallback repeats stages (prefixed `coarse_` for its global pass): all count.
        g = group.get(s["name"].removeprefix("coarse_"))
        if g:
            t[g] += s["seconds"]
    t["total"] = sum(t.values())
    status = out["status"] + ("*" if out.get("icp_start") == "coarse" else "")
    return np.array(out["transform"]), t, status


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--quick", action="store_true", help="skip the 0.1 m-voxel SERC run")
    ap.add_argument("--only", action="append", help="NAME:VOXEL, repeatable: run just these")
    ap.add_argument("--start", action="append", choices=["identity", "perturbed"],
                    help="repeatable: run just these starts (default both); a pair whose truth is not rigid, such as the "
                         "synthetic site's georeferenced TLS → UAV, has no meaningful perturbed start")
    a = ap.parse_args()
    runs = [("kitti_velodyne", 0.5), ("3dmatch_indoor", 0.05), ("bunny", 0.005), ("serc_als_to_uls", 0.5)]
    if not a.quick:
        runs.append(("serc_als_to_uls", 0.1))
    if a.only:
        runs = [(o.split(":")[0], float(o.split(":")[1])) for o in a.only]
    stages = ["voxel", "normals", "fpfh", "ransac", "icp", "total"]
    print(f"{'pair':16} {'voxel':>6} {'start':9} | {'Open3D °':>9} {'m':>8} | {'ours °':>8} {'m':>8} {'status':>14} | "
          + " ".join(f"{s + ' x':>9}" for s in stages))
    totals = {"o3d": 0.0, "ours": 0.0}
    for name, v in runs:
        d = os.path.join(a.data, "registration", name)
        ext = ".ply" if os.path.exists(os.path.join(d, "source.ply")) else ".laz"
        sp, tp = os.path.join(d, "source" + ext), os.path.join(d, "target" + ext)
        src, tgt = load(sp), load(tp)
        gt = np.loadtxt(os.path.join(d, "gt_source_to_target.txt"))
        c = src.mean(axis=0)
        starts = [("identity", None), ("perturbed", perturbed_start(gt, src, 10.0, 2.0, (3.0, -4.0, 0.0)))]
        for label, init in [(label, init) for label, init in starts if not a.start or label in a.start]:
            moved = src if init is None else (init[:3, :3] @ src.T).T + init[:3, 3]
            t_o3d, time_o3d = open3d_pipeline(moved, tgt, v)
            if init is not None:
                t_o3d = t_o3d @ init
            eo = pose_error(gt, t_o3d, c)
            t_us, time_us, status = ours(a.bin, sp, tp, v, init, (10.5, 5.5) if init is not None else None)
            eu = pose_error(gt, t_us, c)
            ratios = " ".join(f"{time_o3d[s] / max(time_us[s], 1e-6):9.1f}" for s in stages)
            print(f"{name:16} {v:6.3f} {label:9} | {eo[0]:9.3f} {eo[1]:8.4f} | {eu[0]:8.3f} {eu[1]:8.4f} {status:>14} | {ratios}")
            print(f"{'':16} {'':6} {'seconds':9} | Open3D " + " ".join(f"{s}={time_o3d[s]:.3f}" for s in stages)
                  + "\n" + f"{'':16} {'':6} {'':9} | ours   " + " ".join(f"{s}={time_us[s]:.3f}" for s in stages), flush=True)
            totals["o3d"] += time_o3d["total"]
            totals["ours"] += time_us["total"]
    print(f"\nall runs: Open3D {totals['o3d']:.2f} s, ours {totals['ours']:.2f} s, ratio {totals['o3d'] / totals['ours']:.1f}x")


if __name__ == "__main__":
    main()
