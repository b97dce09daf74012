//! Orbit / pan / zoom around a site, z up.
//!
//! The view is a target point, a distance, an azimuth (direction from the target to the eye, from
//! +x towards +y) and an elevation, so "up" never rolls and north stays a well-defined direction on
//! screen. Interaction is pivot-centred: orbiting turns the view about the map point under the cursor
//! (when the caller can pick one), the wheel scales the view about the point under the cursor (a
//! homothety, so that point stays exactly under the cursor), and panning moves the grabbed point
//! with the cursor at that point's depth. Left drag orbits; right drag, middle drag or shift+left
//! drag pans; a press and release without movement is a click, reported to the owner.

import { mat4, metresPerPixel, vec3 } from './math.js';

const MIN_ELEVATION = (-10 * Math.PI) / 180;
const MAX_ELEVATION = (89.5 * Math.PI) / 180;
const CLICK_SLOP_PX = 5;
const ORBIT_RAD_PER_PX = 0.006;

/** Rotates `v` about the z axis by `a` radians. */
const rotateZ = (v, a) => [v[0] * Math.cos(a) - v[1] * Math.sin(a), v[0] * Math.sin(a) + v[1] * Math.cos(a), v[2]];

/** Rotates `v` about the unit axis `k` by `a` radians (Rodrigues). */
function rotateAxis(v, k, a) {
  const c = Math.cos(a), s = Math.sin(a);
  const kxv = vec3.cross(k, v);
  const kdv = vec3.dot(k, v);
  return [0, 1, 2].map((i) => v[i] * c + kxv[i] * s + k[i] * kdv * (1 - c));
}

export class OrbitView {
  constructor() {
    this.target = [0, 0, 0];
    this.distance = 50;
    this.azimuth = -Math.PI / 2; // eye south of the target: north is up on screen
    this.elevation = Math.PI / 4;
    this.fovy = (50 * Math.PI) / 180;
  }

  /** The unit direction from the target to the eye. */
  back() {
    const ce = Math.cos(this.elevation);
    return [ce * Math.cos(this.azimuth), ce * Math.sin(this.azimuth), Math.sin(this.elevation)];
  }

  eye() {
    return vec3.add(this.target, vec3.scale(this.back(), this.distance));
  }

  /** Unit right, up and forward vectors of the view. */
  basis() {
    const forward = vec3.scale(this.back(), -1);
    const right = [-Math.sin(this.azimuth), Math.cos(this.azimuth), 0];
    const up = vec3.cross(right, forward);
    return { right, up, forward };
  }

  viewMatrix() {
    return mat4.lookAt(this.eye(), this.target, [0, 0, 1]);
  }

  /** Turns the view by `dAzimuth`, `dElevation` radians about `pivot`, which keeps its place on screen. */
  orbit(pivot, dAzimuth, dElevation) {
    const elevation = Math.min(MAX_ELEVATION, Math.max(MIN_ELEVATION, this.elevation + dElevation));
    const dEl = elevation - this.elevation;
    const azimuth = this.azimuth + dAzimuth;
    // Raising the elevation by dEl is a rotation by −dEl about the horizontal axis across the view.
    const axis = [-Math.sin(azimuth), Math.cos(azimuth), 0];
    const rel = rotateAxis(rotateZ(vec3.sub(this.target, pivot), dAzimuth), axis, -dEl);
    this.target = vec3.add(pivot, rel);
    this.azimuth = azimuth;
    this.elevation = elevation;
  }

  /** Scales the view about `point` by `factor` (< 1 zooms in). */
  zoom(point, factor) {
    const distance = Math.min(1e5, Math.max(0.3, this.distance * factor));
    const f = distance / this.distance;
    this.target = vec3.add(point, vec3.scale(vec3.sub(this.target, point), f));
    this.distance = distance;
  }

  /** Moves the view so what was `dx`, `dy` CSS pixels away moves under the cursor, at view depth `depth`. */
  pan(dx, dy, depth, heightPx) {
    const { right, up } = this.basis();
    const mpp = metresPerPixel(depth, this.fovy, heightPx);
    this.target = vec3.add(this.target, vec3.add(vec3.scale(right, -dx * mpp), vec3.scale(up, dy * mpp)));
  }

  /** Looks at the box `min`..`max` from the current direction, from the nearest distance at which
   *  all eight corners are inside the view (with a small margin). */
  frame(min, max, aspect) {
    const centre = vec3.scale(vec3.add(min, max), 0.5);
    const { right, up } = this.basis();
    const back = this.back();
    const tanY = Math.tan(this.fovy / 2), tanX = tanY * aspect;
    let distance = 1;
    for (const x of [min[0], max[0]]) {
      for (const y of [min[1], max[1]]) {
        for (const z of [min[2], max[2]]) {
          const p = vec3.sub([x, y, z], centre);
          // A corner `b` towards the eye is `distance − b` deep and must fit within tan(half fov) of it.
          const b = vec3.dot(p, back);
          distance = Math.max(distance, b + Math.abs(vec3.dot(p, right)) / tanX, b + Math.abs(vec3.dot(p, up)) / tanY);
        }
      }
    }
    this.target = centre;
    this.distance = distance * 1.08;
  }
}

/** Pointer and wheel input on `canvas` driving `view`. `host` answers:
 *  `pickAt(clientX, clientY)` → site point or null (pivot and zoom centre), `fallbackPoint(clientX,
 *  clientY)` → a point on a plane when nothing is picked, `depthOf(point)`, `changed()`,
 *  `click(clientX, clientY, event)`, `hover(clientX, clientY | null)`. */
export class OrbitControls {
  constructor(canvas, view, host) {
    this.canvas = canvas;
    this.view = view;
    this.host = host;
    this.drag = null;
    this.listeners = [];
    const on = (type, fn, options) => {
      canvas.addEventListener(type, fn, options);
      this.listeners.push([type, fn, options]);
    };
    canvas.style.touchAction = 'none';
    on('contextmenu', (e) => e.preventDefault());
    on('pointerdown', (e) => this.down(e));
    on('pointermove', (e) => this.move(e));
    on('pointerup', (e) => this.up(e));
    on('pointercancel', () => (this.drag = null));
    on('pointerleave', () => host.hover(null));
    on('wheel', (e) => this.wheel(e), { passive: false });
  }

  down(e) {
    if (this.drag) return;
    const pan = e.button === 2 || e.button === 1 || (e.button === 0 && e.shiftKey);
    const grabbed = this.host.pickAt(e.clientX, e.clientY);
    this.drag = {
      id: e.pointerId,
      mode: pan ? 'pan' : 'orbit',
      button: e.button,
      startX: e.clientX,
      startY: e.clientY,
      lastX: e.clientX,
      lastY: e.clientY,
      moved: false,
      pivot: grabbed ?? this.view.target,
      depth: grabbed ? this.host.depthOf(grabbed) : this.view.distance,
    };
    this.canvas.setPointerCapture?.(e.pointerId);
  }

  move(e) {
    const d = this.drag;
    if (!d || d.id !== e.pointerId) {
      if (!d) this.host.hover(e.clientX, e.clientY);
      return;
    }
    const dx = e.clientX - d.lastX, dy = e.clientY - d.lastY;
    d.lastX = e.clientX;
    d.lastY = e.clientY;
    if (!d.moved && Math.hypot(e.clientX - d.startX, e.clientY - d.startY) < CLICK_SLOP_PX) return;
    if (!d.moved) {
      d.moved = true;
      this.host.hover(null);
    }
    if (d.mode === 'orbit') this.view.orbit(d.pivot, -dx * ORBIT_RAD_PER_PX, dy * ORBIT_RAD_PER_PX);
    else this.view.pan(dx, dy, Math.max(d.depth, 0.1), this.canvas.clientHeight || 1);
    this.host.changed();
  }

  up(e) {
    const d = this.drag;
    if (!d || d.id !== e.pointerId) return;
    this.drag = null;
    this.canvas.releasePointerCapture?.(e.pointerId);
    if (!d.moved && d.button === 0) this.host.click(e.clientX, e.clientY, e);
  }

  wheel(e) {
    e.preventDefault();
    const lines = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1;
    const factor = Math.exp(Math.max(-0.5, Math.min(0.5, e.deltaY * lines * 0.0015)));
    const point = this.host.pickAt(e.clientX, e.clientY) ?? this.host.fallbackPoint(e.clientX, e.clientY) ?? this.view.target;
    this.view.zoom(point, factor);
    this.host.changed();
  }

  dispose() {
    for (const [type, fn, options] of this.listeners) this.canvas.removeEventListener(type, fn, options);
    this.listeners = [];
  }
}
