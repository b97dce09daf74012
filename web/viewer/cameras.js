//! CCTV cameras in the scene: a frustum per calibrated camera, hover and click hit-testing, and the
//! field of view of one camera on the map.
//!
//! A frustum is the pyramid from the camera centre C = −Rᵀt to the image corners at a fixed depth
//! (`FRUSTUM_DEPTH_M`), with a tick over the top edge so the image's up is visible. Hit-testing works
//! on the projected frustum edges in screen space: cameras are thin wireframes, so "within a few
//! pixels of an edge" is what a user means by hovering one.
//!
//! The field of view is the part of the site the camera sees: a grid of pixel rays across the image
//! (undistorted with the camera's own lens model) is cast into the map's height grid; the hits form
//! a mesh draped over the terrain, drawn translucent with its outline (the edges used by one cell
//! only). A downward ray that runs off the map ends on the map's edge, so a view over the boundary
//! ends along it; rays above the horizon leave their cells out, so the footprint ends where the
//! camera stops seeing the site. The height grid is coarse and knows no overhangs, so once the
//! server's view of the camera has arrived (`GET /api/v1/cameras/{id}/view`: the same grid of
//! pixels marched into the full map, occlusion included) its hits take the place of the grid's; the
//! rays it does not see hit (sky, holes in the map) keep the height grid's answer.

import { cameraCentre, distanceToSegment2d, pixelRayDirection, pixelToSite, vec3 } from './math.js';
import { GeometryBuilder } from './lines.js';

export const FRUSTUM_DEPTH_M = 5;
const HOVER_PX = 8;
export const FOV_COLUMNS = 24;
export const FOV_ROWS = 18;
const COLORS = {
  normal: [0.35, 0.85, 0.95, 0.95],
  hover: [1, 0.86, 0.25, 1],
  selected: [1, 1, 1, 1],
  fovFill: [0.35, 0.85, 0.95, 0.22],
  fovEdge: [0.55, 0.95, 1, 1],
  fovRay: [0.55, 0.95, 1, 0.35],
};

const finite = (v) => Number.isFinite(v);

/** The drawable form of a camera record, or null when it has no usable pose/intrinsics. */
function prepare(camera) {
  const R = camera?.extrinsics?.rotation, t = camera?.extrinsics?.translation, k = camera?.intrinsics;
  if (!Array.isArray(R) || R.length !== 3 || !R.every((r) => Array.isArray(r) && r.length === 3 && r.every(finite))) return null;
  if (!Array.isArray(t) || t.length !== 3 || !t.every(finite)) return null;
  if (!k || ![k.fx, k.fy, k.cx, k.cy].every(finite) || k.fx === 0 || k.fy === 0) return null;
  const width = finite(camera.entry?.width) ? camera.entry.width : finite(camera.width) ? camera.width : 2 * k.cx + 1;
  const height = finite(camera.entry?.height) ? camera.entry.height : finite(camera.height) ? camera.height : 2 * k.cy + 1;
  const model = { intrinsics: k, extrinsics: { rotation: R, translation: t } };
  const centre = cameraCentre(model.extrinsics);
  // The image spans from the top-left pixel's outer edge (−0.5) to the bottom-right's (size − 0.5).
  const corners = [[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]].map(([u, v]) => pixelToSite(model, u, v, FRUSTUM_DEPTH_M));
  const topMid = pixelToSite(model, width / 2 - 0.5, -0.5, FRUSTUM_DEPTH_M);
  const upTick = pixelToSite(model, width / 2 - 0.5, -0.5 - height * 0.15, FRUSTUM_DEPTH_M);
  const ok = [centre, ...corners, upTick].every((p) => p.every(finite));
  return ok ? { source: camera, id: camera.id, name: String(camera.name ?? camera.id ?? ''), model, width, height, centre, corners, topMid, upTick } : null;
}

export class CameraSet {
  constructor() {
    this.cameras = [];
    this.hovered = null;
    this.selectedId = null;
  }

  /** Replaces the cameras; those without a usable calibration are not drawn. */
  set(list) {
    this.cameras = (Array.isArray(list) ? list : []).map(prepare).filter(Boolean);
    if (this.hovered && !this.cameras.some((c) => c.source === this.hovered.source)) this.hovered = null;
  }

  find(id) {
    return this.cameras.find((c) => c.id === id) ?? null;
  }

  /** The frustum edges of every camera as a segment list `[[a, b], …]`. */
  static edges(c) {
    const [a, b, d, e] = c.corners;
    return [[c.centre, a], [c.centre, b], [c.centre, d], [c.centre, e], [a, b], [b, d], [d, e], [e, a], [a, c.upTick], [c.upTick, b]];
  }

  build() {
    const g = new GeometryBuilder();
    for (const c of this.cameras) {
      const color = c.id === this.selectedId ? COLORS.selected : this.hovered === c ? COLORS.hover : COLORS.normal;
      for (const [a, b] of CameraSet.edges(c)) g.line(a, b, color);
    }
    const labels = this.cameras.map((c) => ({ key: `camera:${c.id}`, position: c.centre, text: c.name, color: COLORS.normal, className: 'st-label st-label-camera' }));
    return { geometry: g.build(), labels };
  }

  /** The camera whose frustum passes within a few pixels of CSS pixel `p`, given `project(point)` →
   *  `[x, y]` or null; the nearest one wins. */
  hitTest(p, project) {
    let best = null, bestDistance = HOVER_PX;
    for (const c of this.cameras) {
      for (const [a, b] of CameraSet.edges(c)) {
        const pa = project(a), pb = project(b);
        if (!pa || !pb) continue;
        const d = distanceToSegment2d(p, pa, pb);
        if (d < bestDistance) {
          bestDistance = d;
          best = c;
        }
      }
    }
    return best;
  }

  /** The field of view of camera `c` on the surface `grid` (a HeightGrid), as overlay geometry;
   *  null when no ray meets the map. `reach` bounds the ray length (metres). `view`, when given, is
   *  the server's view of the camera on the same nodes (`?corners=true&cols=FOV_COLUMNS+1&
   *  rows=FOV_ROWS+1`): its hits are used where it has them. */
  static footprint(c, grid, reach, view = null) {
    const exact = viewFits(view, c) ? view.samples : null;
    const hits = [];
    for (let j = 0; j <= FOV_ROWS; j++) {
      const row = [];
      for (let i = 0; i <= FOV_COLUMNS; i++) {
        const seen = exact?.[j * (FOV_COLUMNS + 1) + i];
        if (seen?.outcome === 'hit' && Array.isArray(seen.point) && seen.point.every(finite)) {
          row.push(seen.point);
          continue;
        }
        const u = -0.5 + (c.width * i) / FOV_COLUMNS, v = -0.5 + (c.height * j) / FOV_ROWS;
        const dir = pixelRayDirection(c.model, u, v);
        const t = grid.intersect(c.centre, dir, reach);
        row.push(t === null ? grid.edgePoint(c.centre, dir, reach) : vec3.add(c.centre, vec3.scale(dir, t)));
      }
      hits.push(row);
    }
    const g = new GeometryBuilder();
    const edgeUse = new Map();
    const useEdge = (a, b) => {
      const key = a < b ? `${a}|${b}` : `${b}|${a}`;
      edgeUse.set(key, (edgeUse.get(key) ?? 0) + 1);
    };
    const id = (i, j) => j * (FOV_COLUMNS + 1) + i;
    let cells = 0;
    for (let j = 0; j < FOV_ROWS; j++) {
      for (let i = 0; i < FOV_COLUMNS; i++) {
        const a = hits[j][i], b = hits[j][i + 1], d = hits[j + 1][i + 1], e = hits[j + 1][i];
        if (!a || !b || !d || !e) continue;
        cells++;
        g.triangle(a, b, d, COLORS.fovFill).triangle(a, d, e, COLORS.fovFill);
        useEdge(id(i, j), id(i + 1, j));
        useEdge(id(i + 1, j), id(i + 1, j + 1));
        useEdge(id(i + 1, j + 1), id(i, j + 1));
        useEdge(id(i, j + 1), id(i, j));
      }
    }
    if (cells === 0) return null;
    const at = (k) => hits[Math.floor(k / (FOV_COLUMNS + 1))][k % (FOV_COLUMNS + 1)];
    for (const [key, n] of edgeUse) {
      if (n !== 1) continue;
      const [a, b] = key.split('|').map(Number);
      g.line(at(a), at(b), COLORS.fovEdge);
    }
    for (const [i, j] of [[0, 0], [FOV_COLUMNS, 0], [FOV_COLUMNS, FOV_ROWS], [0, FOV_ROWS]]) {
      if (hits[j][i]) g.line(c.centre, hits[j][i], COLORS.fovRay);
    }
    return g.build();
  }
}

/** Whether `view` (a `/view` answer) is on the footprint's nodes, and was marched from where
 *  camera `c` now stands: a view of the camera before it was recalibrated is stale. */
function viewFits(view, c) {
  const nodes = Boolean(view?.corners && view.cols === FOV_COLUMNS + 1 && view.rows === FOV_ROWS + 1 && view.samples?.length === view.cols * view.rows);
  const centre = view?.centre;
  const here = !Array.isArray(centre) || (centre.length === 3 && centre.every(finite) && vec3.distance(centre, c.centre) <= VIEW_CENTRE_TOLERANCE);
  return nodes && here;
}

/** How far (metres) the view's camera centre may be from the drawn camera's for the view to
 *  count as the same pose: rounding, not a recalibration. */
const VIEW_CENTRE_TOLERANCE = 1e-3;
