//! Live objects and user markers as they are drawn: what the integrator hands over is validated and
//! turned into sprites, overlay lines and HUD labels here, so the viewer class only composes.
//!
//! Live objects: a disc per object at its ground contact point, coloured by class (person blue,
//! truck/equipment orange, anything else grey), a stem up to about the object's height so it reads
//! in a tilted view, the last `TRAIL_LENGTH` positions of each id as a fading trail, and the 2σ
//! ellipse of its xy covariance. A predicted or degraded object gets a hollow ring instead of a disc
//! and a label that says so; a predicted one also gets a dashed ellipse. A stored position replayed
//! from the history that the server has not yet revised with its smoothed one (`smoothed: false`:
//! the newest seconds of a running site) says `unsmoothed` in its label. Trails are kept here across
//! `setObjects` calls (the caller sends snapshots) and dropped for ids that leave the scene.
//!
//! User markers (e.g. calibration correspondences) are diamonds with a label and an optional colour.

import { ellipseFromCovariance, ellipsePoints } from './math.js';
import { GeometryBuilder } from './lines.js';
import { parseColor } from './gl.js';

export const TRAIL_LENGTH = 30;
const CLASS_STYLE = {
  person: { color: '#3b82f6', height: 1.8 },
  truck: { color: '#f59e0b', height: 3.5 },
  equipment: { color: '#f59e0b', height: 3.0 },
  other: { color: '#9ca3af', height: 1.5 },
};
const MARKER_PX = 14;
const USER_MARKER_PX = 12;

const isPoint = (p) => Array.isArray(p) && p.length >= 3 && Number.isFinite(p[0]) && Number.isFinite(p[1]) && Number.isFinite(p[2]);

export function classStyle(cls) {
  return CLASS_STYLE[cls] ?? CLASS_STYLE.other;
}

export class ObjectMarkers {
  constructor() {
    this.items = [];
    this.trails = new Map(); // id -> [[x, y, z], …], oldest first
  }

  /** Replaces the objects (FusedPosition-like records; an optional `label` string replaces the id
   *  as the label text). Records without an id or a finite position are left out rather than
   *  failing the whole update; the count left out is returned. */
  set(objects) {
    const list = Array.isArray(objects) ? objects : [];
    const items = [];
    for (const o of list) {
      if (!o || (typeof o.id !== 'string' && typeof o.id !== 'number') || !isPoint(o.position)) continue;
      items.push({
        id: String(o.id),
        class: typeof o.class === 'string' ? o.class : 'other',
        position: [o.position[0], o.position[1], o.position[2]],
        covariance: o.covariance,
        predicted: o.predicted === true,
        degraded: o.degraded === true,
        unsmoothed: o.smoothed === false,
        label: typeof o.label === 'string' && o.label ? o.label : String(o.id),
      });
    }
    const present = new Set(items.map((o) => o.id));
    for (const id of [...this.trails.keys()]) if (!present.has(id)) this.trails.delete(id);
    for (const o of items) {
      const trail = this.trails.get(o.id) ?? [];
      const last = trail[trail.length - 1];
      if (!last || Math.hypot(last[0] - o.position[0], last[1] - o.position[1], last[2] - o.position[2]) > 0.01) trail.push(o.position);
      if (trail.length > TRAIL_LENGTH) trail.splice(0, trail.length - TRAIL_LENGTH);
      this.trails.set(o.id, trail);
    }
    this.items = items;
    return list.length - items.length;
  }

  clearTrails() {
    this.trails.clear();
    for (const o of this.items) this.trails.set(o.id, [o.position]);
  }

  /** What is drawn, as the public `objects()` answer. */
  snapshot() {
    return this.items.map((o) => ({ id: o.id, class: o.class, position: [...o.position] }));
  }

  /** `{geometry, sprites, labels}` for the current objects. */
  build() {
    const g = new GeometryBuilder();
    const sprites = [];
    const labels = [];
    for (const o of this.items) {
      const style = classStyle(o.class);
      const color = parseColor(style.color);
      const flagged = o.predicted || o.degraded;
      const trail = this.trails.get(o.id) ?? [];
      // Older trail points fade out, so the direction of travel reads without arrows.
      const alpha = (i) => 0.1 + (0.75 * i) / Math.max(trail.length - 1, 1);
      for (let i = 1; i < trail.length; i++) {
        g.line(trail[i - 1], trail[i], [color[0], color[1], color[2], alpha(i - 1)], [color[0], color[1], color[2], alpha(i)]);
      }
      const top = [o.position[0], o.position[1], o.position[2] + style.height];
      g.line(o.position, top, [color[0], color[1], color[2], 0.9]);
      const cov = Array.isArray(o.covariance) ? o.covariance : null;
      const ellipse = cov && ellipseFromCovariance([cov[0]?.slice(0, 2), cov[1]?.slice(0, 2)], 2);
      if (ellipse && ellipse.a > 0) {
        g.polyline(ellipsePoints(o.position, ellipse, 48), [color[0], color[1], color[2], 0.9], { closed: true, dashed: o.predicted });
      }
      sprites.push({ position: o.position, color, size: MARKER_PX, shape: flagged ? 'ring' : 'disc' });
      const flags = [o.predicted && 'predicted', o.degraded && 'degraded', o.unsmoothed && 'unsmoothed'].filter(Boolean);
      labels.push({
        key: `object:${o.id}`,
        position: top,
        text: flags.length ? `${o.label} (${flags.join(', ')})` : o.label,
        color,
        className: flagged ? 'st-label st-label-object st-label-flagged' : 'st-label st-label-object',
      });
    }
    return { geometry: g.build(), sprites, labels };
  }
}

export class UserMarkers {
  constructor() {
    this.items = [];
  }

  /** Replaces the markers: `[{id, position, label, color?}]`; entries without a finite position are
   *  left out. `color` is a CSS hex colour or `[r, g, b]` in 0..1 (default yellow). */
  set(list) {
    this.items = (Array.isArray(list) ? list : [])
      .filter((m) => m && isPoint(m.position))
      .map((m, i) => ({
        id: m.id === undefined ? String(i) : String(m.id),
        position: [m.position[0], m.position[1], m.position[2]],
        label: m.label === undefined || m.label === null ? '' : String(m.label),
        color: parseColor(m.color, [1, 0.86, 0.2, 1]),
      }));
  }

  build() {
    const sprites = this.items.map((m) => ({ position: m.position, color: m.color, size: USER_MARKER_PX, shape: 'diamond' }));
    const labels = this.items
      .filter((m) => m.label)
      .map((m) => ({ key: `marker:${m.id}`, position: m.position, text: m.label, color: m.color, className: 'st-label st-label-marker' }));
    return { sprites, labels };
  }
}
