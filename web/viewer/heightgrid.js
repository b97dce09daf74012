//! The map as a 2.5D surface for ray casting: the highest point in each cell of an x, y grid built
//! from the drawn level.
//!
//! A camera's field of view is where its image rays meet the site, and the scale bar needs the depth
//! of whatever is at the screen centre; both are ray/surface intersections that must be answered in
//! a frame, for rays that cross the whole site. Marching a ray over a few hundred cells of a height
//! grid does that in microseconds, where the point index (picking.js) would visit millions of points.
//! The highest point wins because that is what a ray from above hits first (walls, roofs, machines).
//! Small holes (cells between sparse points) are filled from their neighbours so rays do not slip
//! through a coarse level; larger gaps stay empty and let rays pass.

import { FLOATS_PER_RECORD as STRIDE, recordBounds } from './points.js';
import { rayBoxRange } from './math.js';

const MAX_CELLS_PER_AXIS = 512;
const FILL_PASSES = 2;
const MAX_GAP_STEPS = 256;

export class HeightGrid {
  /** From a level's records viewed as a Float32Array (`count` records) and the level's voxel side. */
  constructor(positions, count, voxel = 0) {
    const { min, max } = recordBounds(positions, count);
    const [x0, y0, z0] = min, [x1, y1, z1] = max;
    const extent = Math.max(x1 - x0, y1 - y0, 1e-3);
    this.cell = Math.max(extent / MAX_CELLS_PER_AXIS, voxel, 1e-3);
    this.min = [x0, y0];
    this.zMin = z0;
    this.zMax = z1;
    const nx = (this.nx = Math.max(1, Math.ceil((x1 - x0) / this.cell) + 1));
    const ny = (this.ny = Math.max(1, Math.ceil((y1 - y0) / this.cell) + 1));
    const s = 1 / this.cell;
    let h = new Float32Array(nx * ny).fill(-Infinity);
    for (let o = 0, end = count * STRIDE; o < end; o += STRIDE) {
      const ix = Math.min(nx - 1, ((positions[o] - x0) * s) | 0), iy = Math.min(ny - 1, ((positions[o + 1] - y0) * s) | 0);
      const c = iy * nx + ix, z = positions[o + 2];
      if (z > h[c]) h[c] = z;
    }
    for (let c = 0; c < h.length; c++) if (h[c] === -Infinity) h[c] = NaN;
    for (let pass = 0; pass < FILL_PASSES; pass++) h = this.fillHoles(h);
    this.heights = h;
  }

  /** An empty cell with at least 3 filled neighbours takes their mean (a hole inside a surface,
   *  not the edge of the site). */
  fillHoles(h) {
    const out = h.slice();
    for (let iy = 0; iy < this.ny; iy++) {
      for (let ix = 0; ix < this.nx; ix++) {
        const c = iy * this.nx + ix;
        if (!Number.isNaN(h[c])) continue;
        let sum = 0, n = 0;
        for (let dy = -1; dy <= 1; dy++) {
          for (let dx = -1; dx <= 1; dx++) {
            const x = ix + dx, y = iy + dy;
            if (x < 0 || y < 0 || x >= this.nx || y >= this.ny) continue;
            const v = h[y * this.nx + x];
            if (!Number.isNaN(v)) {
              sum += v;
              n++;
            }
          }
        }
        if (n >= 3) out[c] = sum / n;
      }
    }
    return out;
  }

  /** Surface height at (x, y), NaN outside the grid or in a gap. */
  heightAt(x, y) {
    const fx = (x - this.min[0]) / this.cell, fy = (y - this.min[1]) / this.cell;
    if (fx < 0 || fy < 0 || fx >= this.nx || fy >= this.ny) return NaN;
    return this.heights[Math.floor(fy) * this.nx + Math.floor(fx)];
  }

  /** The first `t` ≤ `maxT` where the ray `origin + t·dir` (unit `dir`) goes from above the surface
   *  to at or below it, refined by bisection; null when it never does. Outside the grid is free
   *  space, so a ray entering from the side can hit a wall; a gap inside the grid continues the
   *  surface the ray last crossed, so a grazing ray cannot slip under the ground through a hole
   *  between sparse points. A ray that starts below the surface (a camera under a roof edge)
   *  counts only once it has come out above it. */
  intersect(origin, dir, maxT) {
    const step = this.cell * 0.5;
    // Skip straight to where the ray is within the grid's height range, padded by a step so the
    // first sample is above a flat surface rather than on it.
    let t = 0, end = maxT;
    if (Math.abs(dir[2]) > 1e-9) {
      const tTop = (this.zMax - origin[2]) / dir[2], tBottom = (this.zMin - origin[2]) / dir[2];
      t = Math.max(0, Math.min(tTop, tBottom) - step);
      end = Math.min(maxT, Math.max(tTop, tBottom) + step);
    } else if (origin[2] > this.zMax || origin[2] < this.zMin) {
      return null;
    }
    let held = NaN; // the height of the last cell with points the ray crossed
    const inside = (x, y) => x >= this.min[0] && y >= this.min[1] && x < this.min[0] + this.nx * this.cell && y < this.min[1] + this.ny * this.cell;
    // true: at or below the surface; false: above it or in free space.
    const below = (s, remember) => {
      const x = origin[0] + dir[0] * s, y = origin[1] + dir[1] * s;
      if (!inside(x, y)) return false;
      let h = this.heightAt(x, y);
      if (Number.isNaN(h)) h = held;
      else if (remember) held = h;
      return origin[2] + dir[2] * s <= h;
    };
    // Starting inside a gap (after the skip above), the surface to continue is the last one the
    // ray crossed before it.
    for (let k = 1; k <= MAX_GAP_STEPS && Number.isNaN(held) && t - k * step >= 0; k++) {
      const x = origin[0] + dir[0] * (t - k * step), y = origin[1] + dir[1] * (t - k * step);
      if (!inside(x, y)) break;
      held = this.heightAt(x, y);
    }
    let wasAbove = !below(t, true);
    let prev = t;
    for (let s = t + step; s <= end + step; s += step) {
      const now = Math.min(s, end);
      if (below(now, true)) {
        if (wasAbove) {
          let lo = prev, hi = now;
          for (let i = 0; i < 20; i++) {
            const mid = (lo + hi) / 2;
            if (below(mid, false)) hi = mid;
            else lo = mid;
          }
          return hi;
        }
      } else {
        wasAbove = true;
      }
      prev = now;
      if (now >= end) break;
    }
    return null;
  }

  /** Where a downward ray that meets no surface leaves the map: the last point of the ray over the
   *  grid, dropped onto the surface there (so a field of view that runs off the map ends along the
   *  map's edge). Null for a ray that never crosses the grid or does not point down. */
  edgePoint(origin, dir, maxT) {
    if (!(dir[2] < 0)) return null;
    const range = rayBoxRange(origin, dir, [this.min[0], this.min[1], -Infinity], [this.min[0] + this.nx * this.cell, this.min[1] + this.ny * this.cell, Infinity]);
    if (!range) return null;
    // Not past where the ray goes under the lowest point (it would have hit the surface before), and
    // half a cell back from the edge so the point lands in the grid's last cell, not beside it.
    const t = Math.min(range[1], maxT, (this.zMin - origin[2]) / dir[2]) - (0.5 * this.cell) / Math.max(Math.hypot(dir[0], dir[1]), 1e-9);
    if (!(t > range[0])) return null;
    const x = origin[0] + dir[0] * t, y = origin[1] + dir[1] * t;
    const h = this.heightAt(x, y);
    return [x, y, Number.isNaN(h) ? Math.max(this.zMin, Math.min(this.zMax, origin[2] + dir[2] * t)) : h];
  }
}
