"""Records the FPFH unit-test fixture from Open3D 0.20 (run once; the fixture is committed).

    scripts/reg_venv.sh && scripts/.venv-o3d/bin/python scripts/reg_record_fpfh.py

A known configuration: 120 points on z = 0.3 sin(2x) cos(1.5y) over [-1, 1]² (a jittered grid from
a fixed seed), with their analytic unit normals set explicitly, so the fixture tests FPFH alone and
not normal estimation. FPFH with KDTreeSearchParamHybrid(radius=0.45, max_nn=30): the cap binds for
some points, the radius for others. Output: registration/tests/fixtures/fpfh_open3d.txt, one line
per point: x y z nx ny nz f0 … f32.
"""
import os

import numpy as np
import open3d as o3d

rng = np.random.default_rng(20261213)
n_side = 11
g = np.linspace(-1.0, 1.0, n_side)
xy = np.array([(x, y) for x in g for y in g])[:120]
xy = xy + rng.uniform(-0.06, 0.06, size=xy.shape)
x, y = xy[:, 0], xy[:, 1]
z = 0.3 * np.sin(2 * x) * np.cos(1.5 * y)
dzdx = 0.6 * np.cos(2 * x) * np.cos(1.5 * y)
dzdy = -0.45 * np.sin(2 * x) * np.sin(1.5 * y)
normals = np.stack([-dzdx, -dzdy, np.ones_like(x)], axis=1)
normals /= np.linalg.norm(normals, axis=1, keepdims=True)
pts = np.stack([x, y, z], axis=1)

pcd = o3d.geometry.PointCloud()
pcd.points = o3d.utility.Vector3dVector(pts)
pcd.normals = o3d.utility.Vector3dVector(normals)
fpfh = o3d.pipelines.registration.compute_fpfh_feature(
    pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=0.45, max_nn=30)
).data.T

out = os.path.join(os.path.dirname(__file__), "..", "registration", "tests", "fixtures", "fpfh_open3d.txt")
with open(out, "w") as f:
    f.write(f"# Open3D {o3d.__version__} compute_fpfh_feature, radius 0.45, max_nn 30; x y z nx ny nz fpfh[33]\n")
    for p, nrm, h in zip(np.asarray(pcd.points), np.asarray(pcd.normals), fpfh):
        f.write(" ".join(repr(float(v)) for v in (*p, *nrm)) + " " + " ".join(f"{v:.6g}" for v in h) + "\n")
print("wrote", os.path.normpath(out), len(pts), "points")
