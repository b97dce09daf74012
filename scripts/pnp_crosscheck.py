"""OpenCV's PnP on the cases written by tracking/tests/pnp_vs_opencv.rs, for cross-checking ours.

Input (argv[1]): {"cases": [{"name", "camera_matrix": 3x3, "distortion": [k1,k2,p1,p2,k3],
"object_points": [[x,y,z]...], "image_points": [[u,v]...], "planar": bool, "ransac_threshold": px,
"subset": [indices] (optional: solve on these only, e.g. our inliers)}]}.
Output (stdout): {"opencv": version, "cases": [{"name", "iterative": POSE, "minimal": POSE,
"ransac": POSE + "inliers"}]} with POSE = {"method", "rotation": 3x3, "translation": [3],
"rmse_px": over the points it was solved on}. Run with scripts/.venv-pnp/bin/python.
"""
import json
import sys

import cv2
import numpy as np


def pose(method, rvec, tvec, obj, img, k, dist):
    rot, _ = cv2.Rodrigues(rvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    err = proj.reshape(-1, 2) - img
    rmse = float(np.sqrt(np.mean(np.sum(err * err, axis=1))))
    return {"method": method, "rotation": rot.tolist(), "translation": tvec.reshape(3).tolist(), "rmse_px": rmse}


def run(case):
    k = np.array(case["camera_matrix"], dtype=np.float64)
    dist = np.array(case["distortion"], dtype=np.float64)
    obj_all = np.array(case["object_points"], dtype=np.float64)
    img_all = np.array(case["image_points"], dtype=np.float64)
    subset = case.get("subset")
    obj, img = (obj_all, img_all) if subset is None else (obj_all[subset], img_all[subset])
    out = {"name": case["name"]}

    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if ok:
        out["iterative"] = pose("SOLVEPNP_ITERATIVE", rvec, tvec, obj, img, k, dist)
    minimal = cv2.SOLVEPNP_IPPE if case.get("planar") else cv2.SOLVEPNP_EPNP
    name = "SOLVEPNP_IPPE" if case.get("planar") else "SOLVEPNP_EPNP"
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=minimal)
    if ok:
        out["minimal"] = pose(name, rvec, tvec, obj, img, k, dist)

    cv2.setRNGSeed(0)
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(
        obj_all, img_all, k, dist, iterationsCount=1000,
        reprojectionError=float(case.get("ransac_threshold", 8.0)), confidence=0.999,
        flags=cv2.SOLVEPNP_ITERATIVE)
    if ok and inliers is not None:
        idx = inliers.reshape(-1)
        r = pose("solvePnPRansac", rvec, tvec, obj_all[idx], img_all[idx], k, dist)
        r["inliers"] = idx.tolist()
        out["ransac"] = r
    return out


def main():
    with open(sys.argv[1]) as f:
        cases = json.load(f)["cases"]
    json.dump({"opencv": cv2.__version__, "cases": [run(c) for c in cases]}, sys.stdout)
    print()


if __name__ == "__main__":
    main()
