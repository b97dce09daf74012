//! Which map point is under a pixel, answered on the CPU over the drawn level.
//!
//! The points are bucketed once per level into a 2D grid over x, y (a counting sort: two passes, an
//! offsets table and one permutation, so 3 M points index in tens of milliseconds with no per-cell
//! objects). A query walks the pixel's ray through the grid front to back; the cells it visits are
//! those within the ray's pick radius, which grows with depth (a fixed pixel tolerance is a cone in
//! the world). Points within the tolerance are candidates; the answer is the frontmost surface
//! (candidates within a thin depth band behind the first one) and, inside that band, the point
//! closest to the ray, so a click lands on the surface seen rather than on a point behind it.

import { rayBoxRange, vec3 } from './math.js';
import { FLOATS_PER_RECORD as STRIDE, recordBounds } from './points.js';

const POINTS_PER_CELL = 16;
const MAX_CELLS_PER_AXIS = 2048;

export class PointIndex {
  /** `positions`: the level's records viewed as a Float32Array; `count` records. */
  constructor(positions, count) {
    this.positions = positions;
    this.count = count;
    const { min, max } = recordBounds(positions, count);
    const [x0, y0] = min, [x1, y1] = max;
    this.min = min;
    this.max = max;
    const area = Math.max((x1 - x0) * (y1 - y0), 1e-6);
    const cell = Math.max(Math.sqrt((area * POINTS_PER_CELL) / Math.max(count, 1)), 1e-3);
    this.nx = Math.min(MAX_CELLS_PER_AXIS, Math.max(1, Math.ceil((x1 - x0) / cell) || 1));
    this.ny = Math.min(MAX_CELLS_PER_AXIS, Math.max(1, Math.ceil((y1 - y0) / cell) || 1));
    this.cellX = Math.max((x1 - x0) / this.nx, 1e-6);
    this.cellY = Math.max((y1 - y0) / this.ny, 1e-6);
    const nx = this.nx, ny = this.ny, sx = 1 / this.cellX, sy = 1 / this.cellY, cells = nx * ny;
    const cellOf = new Uint32Array(count);
    const start = new Uint32Array(cells + 1);
    for (let i = 0; i < count; i++) {
      let ix = ((positions[i * STRIDE] - x0) * sx) | 0, iy = ((positions[i * STRIDE + 1] - y0) * sy) | 0;
      if (ix >= nx) ix = nx - 1;
      if (iy >= ny) iy = ny - 1;
      const c = iy * nx + ix;
      cellOf[i] = c;
      start[c + 1]++;
    }
    for (let c = 0; c < cells; c++) start[c + 1] += start[c];
    const fill = start.slice(0, cells);
    const order = new Uint32Array(count);
    for (let i = 0; i < count; i++) order[fill[cellOf[i]]++] = i;
    this.start = start;
    this.order = order;
    this.stamp = new Uint32Array(cells);
    this.query = 0;
  }

  /** The point nearest the ray `origin + t·dir` within `tolerancePx` pixels, where one pixel at view
   *  depth d is `d · pixelAngle` metres and `forward` is the view axis; `{position, index, depth,
   *  pixels}` or null. */
  nearestToRay(origin, dir, forward, pixelAngle, tolerancePx = 6) {
    if (this.count === 0) return null;
    const cosAxis = Math.max(vec3.dot(dir, forward), 1e-3);
    const slack = tolerancePx * pixelAngle;
    const range = rayBoxRange(origin, dir, this.min.map((v) => v - 1), this.max.map((v) => v + 1));
    if (!range) return null;
    if (++this.query === 0xffffffff) {
      this.stamp.fill(0);
      this.query = 1;
    }
    const q = this.query, P = this.positions, cell = Math.min(this.cellX, this.cellY);
    const horizontal = Math.hypot(dir[0], dir[1]);
    const step = horizontal > 1e-6 ? cell / horizontal : range[1] - range[0] + 1;
    let best = null, frontDepth = Infinity;
    const candidates = [];
    for (let ta = range[0]; ta <= range[1]; ta += step) {
      const tb = Math.min(ta + step, range[1]);
      // Once past the frontmost candidate's band, nothing behind can win.
      if (ta * cosAxis > frontDepth + this.band(frontDepth, slack)) break;
      const r = tb * cosAxis * slack;
      const ax = origin[0] + dir[0] * ta, ay = origin[1] + dir[1] * ta;
      const bx = origin[0] + dir[0] * tb, by = origin[1] + dir[1] * tb;
      const x0 = Math.floor((Math.min(ax, bx) - r - this.min[0]) / this.cellX), x1 = Math.floor((Math.max(ax, bx) + r - this.min[0]) / this.cellX);
      const y0 = Math.floor((Math.min(ay, by) - r - this.min[1]) / this.cellY), y1 = Math.floor((Math.max(ay, by) + r - this.min[1]) / this.cellY);
      for (let iy = Math.max(0, y0); iy <= Math.min(this.ny - 1, y1); iy++) {
        for (let ix = Math.max(0, x0); ix <= Math.min(this.nx - 1, x1); ix++) {
          const c = iy * this.nx + ix;
          if (this.stamp[c] === q) continue;
          this.stamp[c] = q;
          for (let k = this.start[c]; k < this.start[c + 1]; k++) {
            const i = this.order[k], o = i * STRIDE;
            const vx = P[o] - origin[0], vy = P[o + 1] - origin[1], vz = P[o + 2] - origin[2];
            const t = vx * dir[0] + vy * dir[1] + vz * dir[2];
            if (t <= 0) continue;
            const depth = vx * forward[0] + vy * forward[1] + vz * forward[2];
            const ex = vx - t * dir[0], ey = vy - t * dir[1], ez = vz - t * dir[2];
            const pixels = Math.sqrt(ex * ex + ey * ey + ez * ez) / (Math.max(depth, 1e-6) * pixelAngle);
            if (pixels > tolerancePx) continue;
            candidates.push({ index: i, depth, pixels });
            if (depth < frontDepth) frontDepth = depth;
          }
        }
      }
    }
    const limit = frontDepth + this.band(frontDepth, slack);
    for (const c of candidates) {
      if (c.depth <= limit && (!best || c.pixels < best.pixels)) best = c;
    }
    if (!best) return null;
    const o = best.index * STRIDE;
    return { position: [P[o], P[o + 1], P[o + 2]], index: best.index, depth: best.depth, pixels: best.pixels };
  }

  /** How far behind the frontmost candidate a point still counts as the same surface: the width of
   *  the pick cone there, and at least a grid cell (the level's point spacing). */
  band(depth, slack) {
    return Number.isFinite(depth) ? Math.max(2 * depth * slack, Math.min(this.cellX, this.cellY)) : 0;
  }
}
