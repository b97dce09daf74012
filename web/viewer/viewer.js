//! The `Viewer`: the 3D scene of a site, composed from the layers in this folder.
//!
//! The page (app.js and its panels) talks only to this class; the names and shapes of its methods
//! and events are the contract, documented on each method. Design choices:
//! - Render on demand: anything that changes the picture calls `requestRender()`, which schedules at
//!   most one animation frame; an idle site costs nothing.
//! - The map streams coarse to fine: every level is fetched at once, each is drawn as it arrives if
//!   it is finer than the one on screen (levels are complete decimations, so the finer one replaces
//!   the coarser), and levels over the point budget are never fetched.
//! - CPU-side helpers (point index for picking, height grid for the field of view and the scale
//!   bar) are built from the level on screen, lazily or when the loading settles, never in the
//!   frame that first shows a level.
//! - WebGL context loss shows a message in the HUD; on restore every layer re-uploads from the CPU
//!   copies it keeps. No WebGL2 at all is a message too, not an exception.

import { mat4, metresPerPixel, niceLength, projectToScreen, unprojectRay, vec3, formatLength } from './math.js';
import { COLOR_MODE_NAMES, PointLayer } from './points.js';
import { GeometryBuilder, OverlayLayer } from './lines.js';
import { SpriteLayer } from './sprites.js';
import { ObjectMarkers, UserMarkers } from './markers.js';
import { CameraSet } from './cameras.js';
import { PointIndex } from './picking.js';
import { HeightGrid } from './heightgrid.js';
import { OrbitView, OrbitControls } from './orbit.js';
import { Hud, thinLabels } from './hud.js';
import { cssColor } from './gl.js';

export const DEFAULT_POINT_BUDGET = 3_000_000;
const BACKGROUND = [0.118, 0.133, 0.153]; // #1e2227: dark and neutral, so an empty canvas is told from a drawn map
const PICK_TOLERANCE_PX = 6;
const SCALE_BAR_MAX_PX = 120;
const HELPERS_DELAY_MS = 250;
const TOOLS = ['navigate', 'measure', 'pick'];
const EVENTS = ['camerahover', 'cameraclick', 'measure', 'pick', 'frame', 'mapversion'];
const MEASURE_COLOR = [1, 0.35, 0.3, 1];

const isBox = (b) => Array.isArray(b) && b.length === 3 && b.every(Number.isFinite);

export class Viewer {
  /** `canvas`: the canvas to draw into (sized by CSS). `options.hud`: a positioned element over the
   *  canvas for the north arrow, scale bar, origin and labels (optional). `options.pointBudget`: the
   *  most points drawn (default 3 M). */
  constructor(canvas, options = {}) {
    this.canvas = canvas;
    this.pointBudget = options.pointBudget ?? DEFAULT_POINT_BUDGET;
    this.hud = new Hud(options.hud ?? null);
    this.listeners = Object.fromEntries(EVENTS.map((e) => [e, new Set()]));
    this.view = new OrbitView();
    this.index = null;
    this.mapGeneration = 0;
    this.levelsLoaded = 0;
    this.drawnLevel = -1;
    this.framed = false;
    this.helpers = { points: null, grid: null, timer: 0 };
    this.cameraSet = new CameraSet();
    this.fovCameraId = null;
    /** The server's view of the FOV camera (`{cameraId, view}`), once it has arrived. */
    this.fovView = null;
    this.objectMarkers = new ObjectMarkers();
    this.userMarkers = new UserMarkers();
    this.tool = 'navigate';
    this.measurement = null; // {a, b?}
    this.frameState = { frames: 0, frameMs: 0 };
    this.frameWaiters = [];
    this.frameRequested = 0;
    this.lost = false;
    this.disposed = false;

    this.gl = canvas.getContext('webgl2', { antialias: false, alpha: false, depth: true, preserveDrawingBuffer: true, powerPreference: 'high-performance' });
    if (!this.gl) {
      this.hud.setMessage('This browser cannot show the 3D view: WebGL2 is not available.');
      return;
    }
    this.createLayers();
    this.onLost = (e) => {
      e.preventDefault();
      this.lost = true;
      this.hud.setMessage('The graphics context was lost; waiting for the browser to restore it…');
    };
    this.onRestored = () => {
      this.lost = false;
      for (const layer of this.layers()) layer.restore(this.gl);
      this.hud.setMessage(null);
      this.requestRender();
    };
    canvas.addEventListener('webglcontextlost', this.onLost);
    canvas.addEventListener('webglcontextrestored', this.onRestored);
    this.resizeObserver = new ResizeObserver(() => this.requestRender());
    this.resizeObserver.observe(canvas);
    this.watchPixelRatio();
    this.controls = new OrbitControls(canvas, this.view, {
      pickAt: (x, y) => this.pick(x, y)?.position ?? null,
      fallbackPoint: (x, y) => this.surfacePoint(x, y),
      depthOf: (p) => vec3.dot(vec3.sub(p, this.view.eye()), this.view.basis().forward),
      changed: () => this.requestRender(),
      click: (x, y) => this.click(x, y),
      hover: (x, y) => this.hover(x, y),
    });
    this.requestRender();
  }

  createLayers() {
    const gl = this.gl;
    this.maxPointSize = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE)?.[1] ?? 64;
    this.points = new PointLayer(gl);
    this.cameraOverlay = new OverlayLayer(gl);
    this.fovOverlay = new OverlayLayer(gl);
    this.objectOverlay = new OverlayLayer(gl);
    this.measureOverlay = new OverlayLayer(gl);
    this.objectSprites = new SpriteLayer(gl);
    this.markerSprites = new SpriteLayer(gl);
    this.measureSprites = new SpriteLayer(gl);
  }

  layers() {
    return [this.points, this.fovOverlay, this.cameraOverlay, this.objectOverlay, this.measureOverlay, this.objectSprites, this.markerSprites, this.measureSprites];
  }

  // ---- events -------------------------------------------------------------------------------

  /** Subscribes `fn` to `event` (camerahover, cameraclick, measure, pick, frame; mapversion when a
   *  map of another version starts loading); returns a function that unsubscribes. */
  on(event, fn) {
    if (!this.listeners[event]) throw new Error(`unknown viewer event \`${event}\`; known: ${EVENTS.join(', ')}`);
    this.listeners[event].add(fn);
    return () => this.off(event, fn);
  }

  off(event, fn) {
    this.listeners[event]?.delete(fn);
  }

  emit(event, payload) {
    for (const fn of this.listeners[event]) fn(payload);
  }

  // ---- the map ------------------------------------------------------------------------------

  /** Loads the map described by `index` (the `/map/lod` answer) through `fetchLevel(level)` →
   *  Promise<ArrayBuffer>, coarse first, each level drawn as it arrives, levels over the point
   *  budget skipped (the coarsest is always loaded). A map already shown (an older version) stays
   *  until the new one's first level arrives. Frames the map if nothing was framed since
   *  the viewer was made or the map cleared. Resolves `{levels, points, drawnLevel}` after the frame
   *  that shows the finest level, or `{cancelled: true}` when another load or `clearMap()` replaced
   *  it; rejects with a clear error for a bad index, a failed fetch or a malformed level. */
  async loadMap(index, fetchLevel, { onProgress, pointBudget = this.pointBudget } = {}) {
    if (!index || !Array.isArray(index.levels) || !isBox(index.min) || !isBox(index.max)) {
      throw new Error('map index: expected {levels: [...], min: [x, y, z], max: [x, y, z]} (GET /api/v1/sites/{id}/map/lod)');
    }
    if (typeof fetchLevel !== 'function') throw new Error('loadMap: fetchLevel must be a function level -> Promise<ArrayBuffer>');
    const levels = index.levels.filter((l) => Number.isInteger(l?.level)).sort((a, b) => a.level - b.level);
    const chosen = levels.filter((l, i) => i === 0 || !(l.points > pointBudget));
    const generation = ++this.mapGeneration;
    const newVersion = index.version !== this.index?.version;
    this.index = index;
    if (newVersion) {
      // A view of the previous map is stale: the footprint falls back to the height grid until
      // whoever asked for it (the cameras panel, on `mapversion`) has the new map's view.
      this.updateFov();
      this.emit('mapversion', { version: index.version });
    }
    this.levelsLoaded = 0;
    if (!this.gl) return { levels: 0, points: 0, drawnLevel: -1 };
    // The previous map (an older version) stays on screen until this one's first level arrives.
    this.points.setMap(index);
    if (!this.framed) {
      this.framed = true;
      this.frameAll();
    }
    this.requestRender();
    let loaded = 0, drawn = -1;
    await Promise.all(
      chosen.map(async (l) => {
        const bytes = await fetchLevel(l.level);
        if (generation !== this.mapGeneration) return;
        loaded++;
        if (l.level > drawn) {
          this.points.setLevel(l.level, bytes);
          this.drawnLevel = drawn = l.level;
          this.voxel = Number.isFinite(l.voxel_m) ? l.voxel_m : 0;
          this.clearHelpers();
          this.scheduleHelpers();
          this.requestRender();
        }
        this.levelsLoaded = loaded;
        onProgress?.(loaded, chosen.length);
      }),
    );
    if (generation !== this.mapGeneration) return { cancelled: true };
    await this.nextFrame();
    if (generation !== this.mapGeneration) return { cancelled: true };
    return { levels: loaded, points: this.points.level?.count ?? 0, drawnLevel: this.drawnLevel };
  }

  /** Removes the map (and cancels a load in progress); the next `loadMap` frames its map. */
  clearMap() {
    this.mapGeneration++;
    this.index = null;
    this.levelsLoaded = 0;
    this.drawnLevel = -1;
    this.framed = false;
    this.clearHelpers();
    this.points?.clear();
    this.updateFov();
    this.requestRender();
  }

  /** `rgb` (the points' colour), `height` (a ramp over the map's z range) or `source` (UAV vs TLS). */
  setColorMode(mode) {
    if (!COLOR_MODE_NAMES.includes(mode)) throw new Error(`colour mode must be one of ${COLOR_MODE_NAMES.join(', ')}, not ${mode}`);
    if (!this.gl) return;
    this.points.setColorMode(mode);
    this.requestRender();
  }

  /** Point size in CSS pixels, 1..10 (scaled by devicePixelRatio when drawn). */
  setPointSize(px) {
    if (!Number.isFinite(px) || px < 1 || px > 10) throw new RangeError(`point size must be 1..10 CSS pixels, not ${px}`);
    if (!this.gl) return;
    this.points.pointSize = px;
    this.requestRender();
  }

  /** The site origin `{lat, lon, h}` (WGS84, degrees and metres) shown in the HUD, or null. */
  setOrigin(origin) {
    this.hud.setOrigin(origin ?? null);
  }

  /** Fits the map bounds in view, or the live objects and cameras when there is no map. */
  frameAll() {
    let min, max;
    if (this.index) {
      [min, max] = [this.index.min, this.index.max];
    } else {
      const points = [...this.objectMarkers.items.map((o) => o.position), ...this.cameraSet.cameras.map((c) => c.centre)];
      if (points.length) {
        min = [0, 1, 2].map((k) => Math.min(...points.map((p) => p[k])) - 10);
        max = [0, 1, 2].map((k) => Math.max(...points.map((p) => p[k])) + 10);
      } else {
        [min, max] = [[-25, -25, 0], [25, 25, 5]];
      }
    }
    this.view.frame(min, max, this.aspect());
    this.requestRender();
  }

  // ---- cameras ------------------------------------------------------------------------------

  /** The site's cameras (the `/cameras` answer); those without a pose are not drawn. */
  setCameras(cameras) {
    this.cameraSet.set(cameras);
    this.rebuildCameras();
    this.updateFov();
    this.requestRender();
  }

  /** Shows camera `cameraId`'s field of view on the map, or none for null; returns whether a
   *  footprint is drawn (false: no such camera, no map, or the camera sees none of it). The
   *  footprint follows the map as finer levels arrive. */
  showFov(cameraId) {
    this.fovCameraId = cameraId ?? null;
    if (this.fovView?.cameraId !== this.fovCameraId) this.fovView = null;
    this.cameraSet.selectedId = this.fovCameraId;
    this.rebuildCameras();
    const drawn = this.updateFov();
    this.requestRender();
    return drawn;
  }

  /** The server's view of camera `cameraId` (a `/cameras/{id}/view?corners=true` answer on the
   *  footprint's nodes); redraws its field of view with the map's exact hits if it is shown. */
  setFovView(cameraId, view) {
    this.fovView = { cameraId, view };
    if (cameraId === this.fovCameraId) {
      this.updateFov();
      this.requestRender();
    }
  }

  /** Whether a `/view` answer was marched into the map drawn now (an older server's answer, with
   *  no version, is taken as current). */
  viewIsCurrent(view) {
    return view?.map_version === undefined || view.map_version === this.index?.version;
  }

  rebuildCameras() {
    if (!this.gl) return;
    const { geometry, labels } = this.cameraSet.build();
    this.cameraOverlay.set(geometry);
    this.cameraLabels = labels;
  }

  updateFov() {
    if (!this.gl) return false;
    const camera = this.fovCameraId === null ? null : this.cameraSet.find(this.fovCameraId);
    const grid = camera && this.heightGrid();
    const view = this.fovView?.cameraId === this.fovCameraId && this.viewIsCurrent(this.fovView.view) ? this.fovView.view : null;
    const geometry = grid && CameraSet.footprint(camera, grid, this.reach(camera.centre), view);
    if (geometry) this.fovOverlay.set(geometry);
    else this.fovOverlay.clear();
    return Boolean(geometry);
  }

  /** How far a ray from `from` may travel and still meet the map. */
  reach(from) {
    if (!this.index) return 1000;
    const centre = vec3.scale(vec3.add(this.index.min, this.index.max), 0.5);
    return vec3.distance(from, centre) + vec3.distance(this.index.min, this.index.max);
  }

  // ---- live objects and markers -------------------------------------------------------------

  /** Replaces the live objects (FusedPosition records; an optional `label` replaces the id as the
   *  label text). Records without an id or a finite position are not drawn. Each id keeps a trail
   *  of its last 30 positions. */
  setObjects(objects) {
    this.objectMarkers.set(objects);
    this.rebuildObjects();
  }

  /** Forgets the trails (e.g. when jumping in history). */
  clearTrails() {
    this.objectMarkers.clearTrails();
    this.rebuildObjects();
  }

  rebuildObjects() {
    if (!this.gl) return;
    const { geometry, sprites, labels } = this.objectMarkers.build();
    this.objectOverlay.set(geometry);
    this.objectSprites.set(sprites);
    this.objectLabels = labels;
    this.requestRender();
  }

  /** The objects as drawn: `[{id, class, position: [x, y, z]}]`. */
  objects() {
    return this.objectMarkers.snapshot();
  }

  /** User markers `[{id, position, label, color?}]` (color: CSS hex or [r, g, b] in 0..1). */
  setMarkers(list) {
    this.userMarkers.set(list);
    if (!this.gl) return;
    const { sprites, labels } = this.userMarkers.build();
    this.markerSprites.set(sprites);
    this.markerLabels = labels;
    this.requestRender();
  }

  // ---- tools and picking --------------------------------------------------------------------

  /** `navigate` (clicks select cameras), `measure` (two clicks on the map measure a distance) or
   *  `pick` (a click on the map emits `pick`). Changing the tool ends a measurement. */
  setTool(tool) {
    if (!TOOLS.includes(tool)) throw new Error(`tool must be one of ${TOOLS.join(', ')}, not ${tool}`);
    this.tool = tool;
    this.canvas.style.cursor = tool === 'navigate' ? '' : 'crosshair';
    this.measurement = null;
    this.rebuildMeasurement();
  }

  /** The map point nearest the ray through viewport pixel (`clientX`, `clientY`) within 6 px:
   *  `{position: [x, y, z]}` or null. */
  pick(clientX, clientY) {
    const points = this.pointIndex();
    if (!points) return null;
    const [px, py] = this.toCanvas(clientX, clientY);
    const m = this.matrices();
    const { origin, dir } = unprojectRay(m.inverse, px, py, m.width, m.height);
    const pixelAngle = metresPerPixel(1, this.view.fovy, m.height);
    const hit = points.nearestToRay(origin, dir, this.view.basis().forward, pixelAngle, PICK_TOLERANCE_PX);
    return hit ? { position: hit.position } : null;
  }

  /** Where the ray through a viewport pixel meets the map surface, or the horizontal plane through
   *  the view target when there is no surface there. */
  surfacePoint(clientX, clientY) {
    const [px, py] = this.toCanvas(clientX, clientY);
    const m = this.matrices();
    const { origin, dir } = unprojectRay(m.inverse, px, py, m.width, m.height);
    const grid = this.helpers.grid;
    const t = grid?.intersect(origin, dir, this.reach(origin));
    if (t !== null && t !== undefined) return vec3.add(origin, vec3.scale(dir, t));
    const z = this.view.target[2];
    const tp = Math.abs(dir[2]) > 1e-6 ? (z - origin[2]) / dir[2] : -1;
    return tp > 0 ? vec3.add(origin, vec3.scale(dir, tp)) : null;
  }

  click(clientX, clientY) {
    if (this.tool === 'navigate') {
      const camera = this.cameraSet.hitTest(this.toCanvas(clientX, clientY), this.projector());
      if (camera) this.emit('cameraclick', { camera: camera.source });
      return;
    }
    const hit = this.pick(clientX, clientY);
    if (!hit) return;
    if (this.tool === 'pick') {
      this.emit('pick', { position: hit.position });
      return;
    }
    if (!this.measurement || this.measurement.b) {
      this.measurement = { a: hit.position };
    } else {
      const { a } = this.measurement, b = hit.position;
      this.measurement.b = b;
      const horizontal = Math.hypot(b[0] - a[0], b[1] - a[1]);
      this.emit('measure', { a, b, distance: vec3.distance(a, b), horizontal, vertical: b[2] - a[2] });
    }
    this.rebuildMeasurement();
  }

  rebuildMeasurement() {
    if (!this.gl) return;
    const m = this.measurement;
    const g = new GeometryBuilder();
    const sprites = [];
    this.measureLabels = [];
    if (m) {
      for (const p of [m.a, m.b].filter(Boolean)) sprites.push({ position: p, color: MEASURE_COLOR, size: 9, shape: 'disc' });
      if (m.b) {
        g.line(m.a, m.b, MEASURE_COLOR);
        const d = vec3.distance(m.a, m.b), h = Math.hypot(m.b[0] - m.a[0], m.b[1] - m.a[1]);
        this.measureLabels.push({
          key: 'measure',
          position: vec3.lerp(m.a, m.b, 0.5),
          text: `${formatLength(d)} (horizontal ${formatLength(h)}, vertical ${formatLength(m.b[2] - m.a[2])})`,
          color: null,
          className: 'st-label st-label-measure',
        });
      }
    }
    this.measureOverlay.set(g.build());
    this.measureSprites.set(sprites);
    this.requestRender();
  }

  hover(clientX, clientY) {
    const camera = clientX === null || clientX === undefined ? null : this.cameraSet.hitTest(this.toCanvas(clientX, clientY), this.projector());
    const before = this.cameraSet.hovered;
    this.cameraSet.hovered = camera;
    if (camera) this.emit('camerahover', { camera: camera.source, clientX, clientY });
    else if (before) this.emit('camerahover', null);
    if (camera !== before) {
      this.rebuildCameras();
      this.requestRender();
    }
  }

  // ---- projection ---------------------------------------------------------------------------

  /** Site point → `[x, y]` in CSS pixels from the canvas's top-left corner, or null when it is
   *  behind the eye. */
  project(point) {
    return this.projector()(point);
  }

  /** `project` for many points under one view (the matrices computed once). */
  projector() {
    const m = this.matrices();
    return (point) => {
      const s = projectToScreen(m.viewProj, point, m.width, m.height);
      return s ? [s[0], s[1]] : null;
    };
  }

  toCanvas(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    return [clientX - r.left, clientY - r.top];
  }

  aspect() {
    return (this.canvas.clientWidth || 1) / (this.canvas.clientHeight || 1);
  }

  /** View, projection and their inverse for the current view and canvas size. */
  matrices() {
    const width = this.canvas.clientWidth || 1, height = this.canvas.clientHeight || 1;
    const eye = this.view.eye();
    let far = this.view.distance * 2 + 10;
    const extra = [...(this.index ? [this.index.min, this.index.max] : []), ...this.cameraSet.cameras.map((c) => c.centre)];
    if (this.index) {
      const [a, b] = [this.index.min, this.index.max];
      for (const x of [a[0], b[0]]) for (const y of [a[1], b[1]]) for (const z of [a[2], b[2]]) extra.push([x, y, z]);
    }
    for (const p of extra) far = Math.max(far, vec3.distance(eye, p) * 1.05 + 1);
    const near = Math.max(far / 20000, Math.min(this.view.distance * 0.02, 1));
    const view = this.view.viewMatrix();
    const projection = mat4.perspective(this.view.fovy, width / height, near, far);
    const viewProj = mat4.multiply(projection, view);
    return { width, height, view, projection, viewProj, inverse: mat4.invert(viewProj) ?? mat4.identity(), eye };
  }

  // ---- CPU-side helpers over the drawn level ------------------------------------------------

  clearHelpers() {
    clearTimeout(this.helpers.timer);
    this.helpers = { points: null, grid: null, timer: 0 };
  }

  /** Builds the helpers once the level on screen has stayed for a moment (a finer one may follow). */
  scheduleHelpers() {
    clearTimeout(this.helpers.timer);
    this.helpers.timer = setTimeout(() => {
      if (this.disposed) return;
      this.heightGrid();
      this.updateFov();
      this.requestRender();
      this.helpers.timer = setTimeout(() => this.disposed || this.pointIndex(), HELPERS_DELAY_MS);
    }, HELPERS_DELAY_MS);
  }

  heightGrid() {
    const level = this.points?.level;
    if (!level) return null;
    this.helpers.grid ??= new HeightGrid(level.positions, level.count, this.voxel ?? 0);
    return this.helpers.grid;
  }

  pointIndex() {
    const level = this.points?.level;
    if (!level) return null;
    this.helpers.points ??= new PointIndex(level.positions, level.count);
    return this.helpers.points;
  }

  // ---- drawing ------------------------------------------------------------------------------

  /** Redraws when devicePixelRatio changes (browser zoom, a window moved to another screen), which
   *  a ResizeObserver does not always report when the CSS size stays the same. */
  watchPixelRatio() {
    if (this.disposed || typeof matchMedia !== 'function') return;
    this.pixelRatioQuery = matchMedia(`(resolution: ${window.devicePixelRatio || 1}dppx)`);
    this.pixelRatioQuery.addEventListener(
      'change',
      () => {
        this.requestRender();
        this.watchPixelRatio();
      },
      { once: true },
    );
  }

  requestRender() {
    if (this.frameRequested || this.disposed) return;
    this.frameRequested = requestAnimationFrame(() => this.render());
  }

  /** Resolves after the next drawn frame. */
  nextFrame() {
    return new Promise((resolve) => {
      this.frameWaiters.push(resolve);
      this.requestRender();
    });
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round((this.canvas.clientWidth || 1) * dpr));
    const height = Math.max(1, Math.round((this.canvas.clientHeight || 1) * dpr));
    if (this.canvas.width !== width || this.canvas.height !== height) {
      this.canvas.width = width;
      this.canvas.height = height;
    }
    return dpr;
  }

  render() {
    this.frameRequested = 0;
    if (this.disposed || !this.gl || this.lost) return;
    const started = performance.now();
    const gl = this.gl;
    const dpr = this.resize();
    const m = this.matrices();
    const frame = { viewProj32: new Float32Array(m.viewProj), dpr, maxPointSize: this.maxPointSize };
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LEQUAL);
    gl.disable(gl.BLEND);
    this.points.draw(frame);
    // Overlays after the points, without depth test (see lines.js), blended.
    gl.disable(gl.DEPTH_TEST);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    for (const layer of [this.fovOverlay, this.cameraOverlay, this.objectOverlay, this.measureOverlay, this.markerSprites, this.objectSprites, this.measureSprites]) {
      layer.draw(frame);
    }
    gl.disable(gl.BLEND);
    this.updateHud(m);
    this.frameState.frames++;
    this.frameState.frameMs = performance.now() - started;
    for (const resolve of this.frameWaiters.splice(0)) resolve();
    this.emit('frame');
  }

  updateHud(m) {
    if (!this.hud.root) return;
    // North: the screen direction of +y at the view target.
    const t = this.view.target;
    const a = projectToScreen(m.viewProj, t, m.width, m.height);
    const b = projectToScreen(m.viewProj, vec3.add(t, [0, this.view.distance * 0.05, 0]), m.width, m.height);
    if (a && b && Math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-3) this.hud.setNorth(Math.atan2(b[0] - a[0], -(b[1] - a[1])));
    // Scale: metres per pixel at the depth of what is at the screen centre.
    const depth = this.centreDepth(m);
    const mpp = metresPerPixel(depth, this.view.fovy, m.height);
    const metres = niceLength(SCALE_BAR_MAX_PX * mpp);
    this.hud.setScale(metres, metres / mpp);
    // Labels, in HUD coordinates (the HUD may not sit exactly on the canvas).
    const hudBox = this.hud.root.getBoundingClientRect(), box = this.canvas.getBoundingClientRect();
    const dx = box.left - hudBox.left, dy = box.top - hudBox.top;
    const labels = [];
    for (const l of [...(this.cameraLabels ?? []), ...(this.markerLabels ?? []), ...(this.objectLabels ?? []), ...(this.measureLabels ?? [])]) {
      const s = projectToScreen(m.viewProj, l.position, m.width, m.height);
      if (!s || s[0] < -50 || s[1] < -20 || s[0] > m.width + 50 || s[1] > m.height + 40) continue;
      labels.push({ key: l.key, text: l.text, x: s[0] + dx, y: s[1] + dy - 6, color: l.color ? cssColor(l.color) : null, className: l.className });
    }
    this.hud.setLabels(thinLabels(labels));
  }

  centreDepth(m) {
    const { origin, dir } = unprojectRay(m.inverse, m.width / 2, m.height / 2, m.width, m.height);
    const t = this.helpers.grid?.intersect(m.eye, dir, this.reach(m.eye));
    if (t !== null && t !== undefined) return t;
    return Math.max(vec3.dot(vec3.sub(this.view.target, origin), dir), 0.01);
  }

  /** `{points, levels, drawnLevel, frameMs, frames}`: points drawn, levels loaded of the current
   *  map, the level on screen (−1: none), the last frame's CPU time and the frames drawn so far. */
  stats() {
    return {
      points: this.points?.level?.count ?? 0,
      levels: this.levelsLoaded,
      drawnLevel: this.drawnLevel,
      frameMs: this.frameState.frameMs,
      frames: this.frameState.frames,
    };
  }

  dispose() {
    if (this.disposed) return;
    this.disposed = true;
    this.mapGeneration++;
    cancelAnimationFrame(this.frameRequested);
    this.clearHelpers();
    this.resizeObserver?.disconnect();
    this.controls?.dispose();
    if (this.gl) {
      this.canvas.removeEventListener('webglcontextlost', this.onLost);
      this.canvas.removeEventListener('webglcontextrestored', this.onRestored);
      for (const layer of this.layers()) layer.dispose();
    }
    this.hud.dispose();
    for (const set of Object.values(this.listeners)) set.clear();
    for (const resolve of this.frameWaiters.splice(0)) resolve();
  }
}
