"""How well can identities be kept on WILDTRACK's own annotations?

Tracks the annotated ground positions themselves (perfect detections: every person, every frame,
exactly where the truth says) with an online constant-velocity Kalman filter and a global
assignment per frame, and writes the result in the fused-objects format for `sitetwin eval-3d`.
Whatever identity errors remain are due to the annotations' own motion at 2 Hz, not to detection,
calibration or back-projection: it is the bar an online tracker cannot beat on these annotations.
Also prints how jerky the annotated motion is.

    python wildtrack_bound.py TRUTH.jsonl OUT_PREFIX
writes OUT_PREFIX-q{Q}-g{G}.jsonl for a few filter settings; see wildtrack_bound.sh.
"""
import collections
import json
import sys

import numpy as np
from scipy.optimize import linear_sum_assignment

MEASUREMENT_STD = 0.05  # the annotation grid is 2.5 cm


def load(path):
    steps = {}
    for line in open(path):
        if line.strip():
            d = json.loads(line)
            steps[round(d["t"], 3)] = d["objects"]
    return steps


def motion_report(steps):
    paths = collections.defaultdict(dict)
    for t, objs in steps.items():
        for o in objs:
            paths[o["id"]][t] = np.array(o["position"][:2])
    times = sorted(steps)
    dt = float(np.median(np.diff(times)))
    speed, residual, still = [], [], 0
    for p in paths.values():
        ts = sorted(p)
        for a, b in zip(ts, ts[1:]):
            if abs(b - a - dt) < 1e-6:
                step = np.linalg.norm(p[b] - p[a])
                speed.append(step / dt)
                still += step == 0.0
        for a, b, c in zip(ts, ts[1:], ts[2:]):
            if abs(b - a - dt) < 1e-6 and abs(c - b - dt) < 1e-6:
                residual.append(np.linalg.norm(p[c] - 2 * p[b] + p[a]))
    speed, residual = np.array(speed), np.array(residual)
    print(f"annotations: {len(paths)} people, {len(times)} frames, {dt:.2f} s apart")
    print(f"  frame-to-frame speed: median {np.median(speed):.2f} m/s, {int((speed > 3).sum())} steps faster than 3 m/s, fastest {speed.max():.1f} m/s; {still} of {len(speed)} steps do not move")
    print(f"  departure from constant velocity over one frame: median {np.median(residual):.3f} m, p90 {np.percentile(residual, 90):.3f} m, p99 {np.percentile(residual, 99):.3f} m")
    nearest = []
    for objs in steps.values():
        xy = np.array([o["position"][:2] for o in objs])
        if len(xy) > 1:
            d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 1e9
            nearest.extend(d.min(axis=1))
    nearest = np.array(nearest)
    print(f"  another person within 0.75 m: {np.mean(nearest < 0.75):.1%} of samples, within 1 m: {np.mean(nearest < 1.0):.1%}")


class Track:
    def __init__(self, ident, z, t):
        self.id, self.t, self.last = ident, t, t
        self.x = np.array([z[0], z[1], 0.0, 0.0])
        self.p = np.diag([MEASUREMENT_STD**2] * 2 + [1.0, 1.0])

    def predict(self, t, q):
        dt = t - self.t
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        g = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        qm = q * np.kron(g, np.eye(2))
        self.x, self.p, self.t = f @ self.x, f @ self.p @ f.T + qm, t

    def innovation(self, z):
        s = self.p[:2, :2] + np.eye(2) * MEASUREMENT_STD**2
        return z - self.x[:2], s

    def update(self, z):
        y, s = self.innovation(z)
        k = self.p[:, :2] @ np.linalg.inv(s)
        self.x, self.p = self.x + k @ y, (np.eye(4) - k[:, :2] @ np.eye(2, 4)) @ self.p


def track(steps, q, gate, max_lost=2.0):
    tracks, next_id, out = [], 1, []
    for t in sorted(steps):
        z = [np.array(o["position"][:2]) for o in steps[t]]
        for k in tracks:
            k.predict(t, q)
        used = set()
        if tracks and z:
            cost = np.full((len(z), len(tracks)), 1e6)
            for i, zi in enumerate(z):
                for j, k in enumerate(tracks):
                    y, s = k.innovation(zi)
                    if np.linalg.norm(y) < gate:
                        cost[i, j] = y @ np.linalg.solve(s, y) + np.log(np.linalg.det(s))
            for i, j in zip(*linear_sum_assignment(cost)):
                if cost[i, j] < 1e6:
                    tracks[j].update(z[i])
                    tracks[j].last = t
                    used.add(i)
        for i, zi in enumerate(z):
            if i not in used:
                tracks.append(Track(next_id, zi, t))
                next_id += 1
        tracks = [k for k in tracks if t - k.last <= max_lost]
        objs = [{"id": str(k.id), "class": "person", "position": [k.x[0], k.x[1], 0.0], "covariance": [[0.0025, 0, 0], [0, 0.0025, 0], [0, 0, 0.0025]], "velocity": [k.x[2], k.x[3], 0.0], "method": "raymarch", "predicted": False, "degraded": False, "sources": []} for k in tracks if k.last == t]
        out.append({"t": t, "objects": objs})
    return out


def main():
    truth, prefix = sys.argv[1], sys.argv[2]
    steps = load(truth)
    motion_report(steps)
    for q in (0.3, 1.0, 3.0):
        for gate in (1.0, 1.5, 2.5):
            path = f"{prefix}-q{q}-g{gate}.jsonl"
            with open(path, "w") as f:
                for line in track(steps, q, gate):
                    f.write(json.dumps(line) + "\n")
            print(path)


if __name__ == "__main__":
    main()
