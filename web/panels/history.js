// The history panel: loads the stored trajectories of a time range (one object or all), plays them
// back with a time slider, and exports the selection as GeoJSON or MF-JSON.
//
// Playback shows every object where it was stored at the slider's time: linear interpolation between
// the two stored samples around it, nothing outside the object's samples or across a gap of more than
// MAX_GAP_S (an object that was not seen is not drawn as if it had walked in a straight line). The
// exports are the server's own documents (`format=geojson|mfjson`), pages merged, so the page and the
// API can never disagree about the format.

import { el, fromLocalInput, toLocalInput, utcText } from '../api.js';
import { shortId } from './live.js';

const MAX_GAP_S = 2;
const DEFAULT_SPAN_S = 600;
const PAGE = 10000;
const PARALLEL = 4;

/** Index of the last sample with t ≤ `t` (−1 when `t` is before the first). */
export function lastAtOrBefore(ts, t) {
  let lo = 0;
  let hi = ts.length - 1;
  if (hi < 0 || t < ts[0]) return -1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (ts[mid] <= t) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

/** The stored position of one trajectory at `t`, or null when it has none there. */
export function positionAt(track, t) {
  const i = lastAtOrBefore(track.t, t);
  if (i < 0) return null;
  const p = track.points[i];
  if (track.t[i] === t) return { point: p, position: p.position };
  if (i === track.t.length - 1) return null;
  const t0 = track.t[i];
  const t1 = track.t[i + 1];
  if (t1 - t0 > MAX_GAP_S) return null;
  const w = (t - t0) / (t1 - t0);
  const q = track.points[i + 1];
  return { point: w < 0.5 ? p : q, position: p.position.map((v, k) => v + w * (q.position[k] - v)) };
}

export class HistoryPanel {
  constructor({ api, viewer, state, status }) {
    this.api = api;
    this.viewer = viewer;
    this.state = state;
    this.status = status;
    this.site = null;
    this.tracks = []; // [{id, class, t: Float64Array, points: [PositionJson]}]
    this.range = null;
    this.summary = ''; // what the loaded range holds, for the time line
    this.playing = false;
    this.$from = document.getElementById('history-from');
    this.$to = document.getElementById('history-to');
    this.$object = document.getElementById('history-object');
    this.$slider = document.getElementById('history-slider');
    this.$play = document.getElementById('history-play');
    this.$live = document.getElementById('history-live');
    this.$time = document.getElementById('history-time');
    this.$geojson = document.getElementById('export-geojson');
    this.$mfjson = document.getElementById('export-mfjson');

    document.getElementById('history-panel').addEventListener('toggle', (e) => { if (e.target.open) this.prefill().catch((err) => status(err.message)); });
    document.getElementById('history-load').addEventListener('click', () => this.load().catch((err) => this.fail(err)));
    this.$slider.addEventListener('input', () => this.seek(Number(this.$slider.value)));
    this.$play.addEventListener('click', () => (this.playing ? this.pause() : this.play()));
    this.$live.addEventListener('click', () => this.backToLive());
    this.$geojson.addEventListener('click', () => this.export('geojson').catch((err) => this.fail(err)));
    this.$mfjson.addEventListener('click', () => this.export('mfjson').catch((err) => this.fail(err)));
  }

  open(site) {
    this.close();
    this.site = site;
    if (document.getElementById('history-panel').open) this.prefill().catch((err) => this.status(err.message));
  }

  close() {
    this.backToLive();
    this.site = null;
    this.tracks = [];
    this.range = null;
    this.$object.replaceChildren(el('option', { value: '' }, 'all'));
    this.setLoaded(false);
  }

  fail(err) {
    this.$time.textContent = err.message;
    this.$time.className = 'error';
  }

  /** Every object of the site over all time (paged), for the object choice and the default range. */
  async allObjects(from, to) {
    const objects = [];
    let cursor = null;
    do {
      const q = new URLSearchParams({ from: String(from), to: String(to), limit: String(PAGE) });
      if (cursor) q.set('cursor', cursor);
      const page = await this.api.json(`/api/v1/sites/${this.site.id}/objects?${q}`);
      objects.push(...page.objects);
      cursor = page.next_cursor;
    } while (cursor);
    return objects;
  }

  /** Prefills the range with the last ten minutes of what is stored, and the object choice. */
  async prefill() {
    const site = this.site;
    if (!site) return;
    const objects = await this.allObjects(0, Date.now() / 1000 + 86400);
    if (site !== this.site) return;
    this.$object.replaceChildren(el('option', { value: '' }, `all (${objects.length})`),
      ...objects.map((o) => el('option', { value: o.id }, `${shortId(o.id)} · ${o.class} · ${utcText(o.first_t).slice(11, 19)}–${utcText(o.last_t).slice(11, 19)}`)));
    if (objects.length === 0) {
      this.$time.textContent = 'nothing stored yet';
      return;
    }
    const first = Math.min(...objects.map((o) => o.first_t));
    const last = Math.max(...objects.map((o) => o.last_t));
    if (!this.$from.value || !this.$to.value) {
      this.$from.value = toLocalInput(Math.max(first, last - DEFAULT_SPAN_S));
      this.$to.value = toLocalInput(Math.ceil(last));
    }
    this.$time.className = 'muted';
    this.$time.textContent = `stored: ${utcText(first)} – ${utcText(last)} UTC`;
  }

  /** Loads the trajectories of the chosen range and object(s) and switches the view to history. */
  async load() {
    const site = this.site;
    if (!site) return;
    const from = fromLocalInput(this.$from.value);
    const to = fromLocalInput(this.$to.value);
    if (!Number.isFinite(from) || !Number.isFinite(to) || to < from) throw new Error('choose a time range: from before to');
    this.$time.className = 'muted';
    this.$time.textContent = 'loading…';
    const only = this.$object.value;
    const ids = only ? [{ id: only }] : await this.allObjects(from, to);
    const tracks = [];
    let next = 0;
    const worker = async () => {
      while (next < ids.length) {
        const { id } = ids[next++];
        const track = await this.trajectory(id, from, to);
        if (track.points.length) tracks.push(track);
      }
    };
    await Promise.all(Array.from({ length: PARALLEL }, worker));
    if (site !== this.site) return;
    tracks.sort((a, b) => (a.id < b.id ? -1 : 1));
    this.tracks = tracks;
    this.range = { from, to };
    const count = tracks.reduce((n, t) => n + t.points.length, 0);
    // The server revises stored positions with smoothed ones a couple of seconds after they are
    // fused; the newest ones of a running site are still the live, filtered ones.
    const smoothed = tracks.reduce((n, t) => n + t.points.filter((p) => p.smoothed).length, 0);
    this.$slider.min = String(from);
    this.$slider.max = String(to);
    this.$slider.value = String(from);
    this.setLoaded(true);
    this.state.mode = 'history';
    this.viewer.clearTrails();
    this.summary = `${tracks.length} objects, ${count.toLocaleString()} positions (${smoothed === count ? 'all' : smoothed.toLocaleString()} smoothed)`;
    this.seek(from);
  }

  async trajectory(id, from, to) {
    const points = [];
    let cursor = null;
    let object = null;
    do {
      const q = new URLSearchParams({ from: String(from), to: String(to), limit: String(PAGE) });
      if (cursor) q.set('cursor', cursor);
      const page = await this.api.json(`/api/v1/objects/${encodeURIComponent(id)}/trajectory?${q}`);
      object = page;
      points.push(...page.points);
      cursor = page.next_cursor;
    } while (cursor);
    return { id, class: object.class, t: Float64Array.from(points, (p) => p.t), points };
  }

  setLoaded(loaded) {
    for (const b of [this.$slider, this.$play, this.$live, this.$geojson, this.$mfjson]) b.disabled = !loaded;
    if (!loaded) this.summary = '';
  }

  /** Shows every loaded object at its stored position at `t`. */
  seek(t) {
    if (!this.range) return;
    this.state.mode = 'history';
    const shown = [];
    for (const track of this.tracks) {
      const at = positionAt(track, t);
      if (!at) continue;
      shown.push({ ...at.point, id: track.id, label: shortId(track.id), class: track.class, position: at.position });
    }
    this.state.history = { t, objects: shown.length };
    this.viewer.setObjects(shown);
    this.$time.className = 'muted';
    this.$time.textContent = `${utcText(t)} UTC · ${shown.length} shown · ${this.summary}`;
  }

  play() {
    if (!this.range) return;
    this.playing = true;
    this.$play.textContent = 'Pause';
    let last = performance.now();
    if (Number(this.$slider.value) >= this.range.to) this.$slider.value = String(this.range.from);
    const tick = (now) => {
      if (!this.playing) return;
      const speed = Number(document.getElementById('history-speed').value);
      const t = Math.min(this.range.to, Number(this.$slider.value) + ((now - last) / 1000) * speed);
      last = now;
      this.$slider.value = String(t);
      this.seek(t);
      if (t >= this.range.to) this.pause();
      else requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  pause() {
    this.playing = false;
    this.$play.textContent = 'Play';
  }

  backToLive() {
    this.pause();
    if (this.state.mode === 'history') {
      this.state.mode = 'live';
      this.viewer.clearTrails();
      this.viewer.setObjects((this.state.live?.lastStep?.objects || []).map((o) => ({ ...o, label: shortId(o.id) })));
    }
    this.$live.disabled = true;
  }

  /** Downloads the loaded selection as one FeatureCollection of the server's per-object documents. */
  async export(format) {
    if (!this.range) return;
    const { from, to } = this.range;
    const features = [];
    for (const track of this.tracks) {
      let feature = null;
      let cursor = null;
      do {
        const q = new URLSearchParams({ from: String(from), to: String(to), limit: String(PAGE), format });
        if (cursor) q.set('cursor', cursor);
        const page = await this.api.json(`/api/v1/objects/${encodeURIComponent(track.id)}/trajectory?${q}`);
        cursor = page.next_cursor;
        delete page.next_cursor;
        feature = feature ? mergePages(format, feature, page) : page;
      } while (cursor);
      features.push(feature);
    }
    const doc = { type: 'FeatureCollection', features };
    const blob = new Blob([JSON.stringify(doc)], { type: format === 'geojson' ? 'application/geo+json' : 'application/json' });
    const name = `sitetwin-${this.site.name}-${toLocalInput(from)}-${toLocalInput(to)}.${format === 'geojson' ? 'geojson' : 'mf.json'}`;
    const a = el('a', { href: URL.createObjectURL(blob), download: name.replaceAll(':', '') });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  }
}

/** Appends the next page of one object's trajectory document to the first. */
function mergePages(format, a, b) {
  if (format === 'geojson') {
    const coords = [...geometryCoordinates(a.geometry), ...geometryCoordinates(b.geometry)];
    a.geometry = coords.length === 1 ? { type: 'Point', coordinates: coords[0] } : { type: 'LineString', coordinates: coords };
    a.properties.times.push(...b.properties.times);
    a.properties.t.push(...b.properties.t);
  } else {
    a.temporalGeometry.coordinates.push(...b.temporalGeometry.coordinates);
    a.temporalGeometry.datetimes.push(...b.temporalGeometry.datetimes);
    const d = a.temporalGeometry.datetimes;
    if (d.length) a.time = [d[0], d[d.length - 1]];
  }
  return a;
}

function geometryCoordinates(g) {
  if (!g) return [];
  return g.type === 'Point' ? [g.coordinates] : g.coordinates;
}
