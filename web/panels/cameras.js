// The cameras panel: the site's cameras as frustums on the map (hover for name, resolution and
// reprojection error; click a camera or its row for its field of view on the map), and the
// video column (cameras that send images: stream state, rate, drops; refreshed every few seconds), and the
// calibration helper: pixel ↔ map correspondences, the map point picked in 3D, a calibration run by
// the server (`PUT` of the camera's entry without extrinsics), the per-point reprojection errors.

import { el } from '../api.js';
import { FOV_COLUMNS, FOV_ROWS } from '../viewer/cameras.js';
import { videoProblem, videoSummary } from './video_status.js';

const VIDEO_POLL_MS = 5000;

export class CamerasPanel {
  constructor({ api, viewer, status }) {
    this.api = api;
    this.viewer = viewer;
    this.status = status;
    this.site = null;
    this.cameras = [];
    this.selected = null;
    this.calibrating = null; // the camera whose correspondences are being edited
    this.pickRow = null; // the row waiting for a map pick
    this.$list = document.getElementById('camera-list');
    this.$calib = document.getElementById('calibration');
    this.$rows = document.getElementById('calib-rows');
    this.$calibStatus = document.getElementById('calib-status');
    this.tooltip = null;
    this.videoCells = new Map(); // camera id → its video cell, for cameras with a `video` block
    this.videoTimer = null;

    viewer.on('cameraclick', ({ camera }) => this.select(camera.id));
    viewer.on('camerahover', (hit) => this.hover(hit));
    viewer.on('pick', ({ position }) => this.picked(position));
    // The view the footprint shows is of one map version: a new map needs a new view.
    viewer.on('mapversion', () => { if (this.selected) this.fetchView(this.selected); });
    document.getElementById('calib-add').addEventListener('click', () => this.addRow({ pixel: ['', ''], site: ['', '', ''] }));
    document.getElementById('calib-run').addEventListener('click', () => this.calibrate().catch((e) => this.calibFailed(e.message)));
    document.getElementById('calib-close').addEventListener('click', () => this.closeCalibration());
  }

  async open(site) {
    this.close();
    this.site = site;
    await this.reload();
    this.videoTimer = setInterval(() => this.refreshVideo(), VIDEO_POLL_MS);
  }

  close() {
    this.site = null;
    clearInterval(this.videoTimer);
    this.videoTimer = null;
    this.videoCells.clear();
    this.cameras = [];
    this.selected = null;
    this.closeCalibration();
    this.viewer.setCameras([]);
    this.viewer.showFov(null);
    this.$list.replaceChildren();
  }

  async reload() {
    const site = this.site;
    const cameras = await this.api.json(`/api/v1/sites/${site.id}/cameras`);
    if (site !== this.site) return;
    this.cameras = cameras;
    this.viewer.setCameras(cameras);
    this.videoCells.clear();
    this.$list.replaceChildren(...cameras.map((c) => {
      const calibrate = el('button', { type: 'button', onclick: (e) => { e.stopPropagation(); this.openCalibration(c.id); } }, 'calibrate');
      const video = el('td', { class: 'video-status' }, c.entry.video ? '…' : videoSummary(null));
      if (c.entry.video) this.videoCells.set(c.id, video);
      return el('tr', { dataset: { cameraId: c.id }, class: c.id === this.selected ? 'selected' : undefined, onclick: () => this.select(c.id) },
        el('td', {}, c.name), el('td', {}, `${c.entry.width}×${c.entry.height}`), el('td', {}, rmseText(c)), video, el('td', {}, calibrate));
    }));
    this.refreshVideo();
    // A recalibrated camera sees another part of the map: its shown view is stale.
    if (this.selected) this.fetchView(this.selected);
  }

  /** Reads each video camera's feed; a failed read shows `?` and tries again at the next poll. */
  refreshVideo() {
    for (const [id, cell] of this.videoCells) {
      this.api.json(`/api/v1/cameras/${id}/video`).then((status) => {
        cell.textContent = videoSummary(status);
        cell.title = videoProblem(status);
      }, () => {
        cell.textContent = '?';
      });
    }
  }

  /** Shows the camera's field of view; a second click on the same camera hides it (unless `keep`). */
  select(id, keep = false) {
    this.selected = this.selected === id && !keep ? null : id;
    this.viewer.showFov(this.selected);
    for (const tr of this.$list.children) tr.classList.toggle('selected', tr.dataset.cameraId === this.selected);
    if (this.selected) this.fetchView(this.selected);
  }

  /** Asks the server what camera `id` sees of the map (occlusion included) on the footprint's
   *  nodes; the height-grid footprint stays where it cannot say (no map yet, an older server). */
  async fetchView(id) {
    const query = `corners=true&cols=${FOV_COLUMNS + 1}&rows=${FOV_ROWS + 1}`;
    try {
      const view = await this.api.json(`/api/v1/cameras/${encodeURIComponent(id)}/view?${query}`);
      if (this.selected === id) this.viewer.setFovView(id, view);
    } catch {
      // The approximate footprint is already drawn.
    }
  }

  hover(hit) {
    const hud = document.getElementById('hud');
    if (!hit) {
      this.tooltip?.remove();
      this.tooltip = null;
      return;
    }
    const c = hit.camera;
    const rect = hud.getBoundingClientRect();
    if (!this.tooltip) {
      this.tooltip = el('div', { class: 'camera-tooltip', style: 'position:absolute;background:#fff;color:#1d232a;padding:.2rem .4rem;border-radius:4px;font-size:12px' });
      hud.append(this.tooltip);
    }
    this.tooltip.textContent = `${c.name} · ${c.entry.width}×${c.entry.height} · reprojection ${rmseText(c)} px`;
    this.tooltip.style.left = `${hit.clientX - rect.left + 12}px`;
    this.tooltip.style.top = `${hit.clientY - rect.top + 12}px`;
  }

  openCalibration(id) {
    const camera = this.cameras.find((c) => c.id === id);
    if (!camera) return;
    this.calibrating = camera;
    this.$calib.hidden = false;
    document.getElementById('calib-camera').textContent = camera.name;
    this.$rows.replaceChildren();
    for (const c of camera.entry.correspondences || []) this.addRow(c);
    if (!(camera.entry.correspondences || []).length) for (let i = 0; i < 6; i += 1) this.addRow({ pixel: ['', ''], site: ['', '', ''] });
    this.showResiduals(camera.calibration);
    this.$calibStatus.className = 'muted';
    this.$calibStatus.textContent = rmseText(camera) === '—' ? 'no reprojection error yet' : `reprojection RMSE ${rmseText(camera)} px`;
    this.select(id, true);
  }

  closeCalibration() {
    this.calibrating = null;
    this.pickRow = null;
    this.$calib.hidden = true;
    this.$rows.replaceChildren();
    this.viewer.setMarkers([]);
    this.viewer.setTool('navigate');
  }

  addRow(c) {
    const input = (v) => el('input', { type: 'number', step: 'any', value: v === '' ? '' : String(v) });
    const cells = [...c.pixel.map(input), ...c.site.map(input)];
    const pick = el('button', { type: 'button', title: 'pick this point on the map' }, 'pick');
    const remove = el('button', { type: 'button', title: 'remove this row' }, '×');
    const error = el('td', { class: 'muted' }, '');
    const tr = el('tr', {}, ...cells.map((i) => el('td', {}, i)), el('td', {}, pick, remove), error);
    pick.addEventListener('click', () => {
      this.pickRow = tr;
      this.viewer.setTool('pick');
      this.$calibStatus.className = 'muted';
      this.$calibStatus.textContent = 'click the map point of this row';
    });
    remove.addEventListener('click', () => { tr.remove(); this.showMarkers(); });
    for (const i of cells) i.addEventListener('change', () => this.showMarkers());
    this.$rows.append(tr);
    this.showMarkers();
  }

  picked(position) {
    if (!this.pickRow || !this.calibrating) return;
    const inputs = this.pickRow.querySelectorAll('input');
    position.forEach((v, k) => { inputs[2 + k].value = v.toFixed(3); });
    this.pickRow = null;
    this.viewer.setTool('navigate');
    this.$calibStatus.textContent = '';
    this.showMarkers();
  }

  /** The rows as correspondences; throws naming the first incomplete row. */
  correspondences() {
    return [...this.$rows.children].map((tr, i) => {
      const v = [...tr.querySelectorAll('input')].map((x) => (x.value === '' ? NaN : Number(x.value)));
      if (v.some((x) => !Number.isFinite(x))) throw new Error(`row ${i + 1} is incomplete: give u, v and the map point x, y, z`);
      return { pixel: [v[0], v[1]], site: [v[2], v[3], v[4]] };
    });
  }

  showMarkers() {
    const markers = [];
    [...this.$rows.children].forEach((tr, i) => {
      const v = [...tr.querySelectorAll('input')].slice(2).map((x) => Number(x.value));
      if (v.every((x) => Number.isFinite(x)) && tr.querySelectorAll('input')[2].value !== '') markers.push({ id: `c${i}`, position: v, label: String(i + 1) });
    });
    this.viewer.setMarkers(markers);
  }

  async calibrate() {
    const camera = this.calibrating;
    if (!camera) return;
    const correspondences = this.correspondences();
    if (correspondences.length < 4) throw new Error('give at least 4 correspondences (6 or more spread over the image is better)');
    const { extrinsics: _old, ...entry } = camera.entry;
    this.$calibStatus.className = 'muted';
    this.$calibStatus.textContent = 'calibrating…';
    const updated = await this.api.send('PUT', `/api/v1/cameras/${camera.id}`, { ...entry, correspondences });
    this.calibrating = updated;
    this.showResiduals(updated.calibration);
    this.$calibStatus.textContent = `calibrated (${updated.calibration.solver || 'given'}): RMSE ${rmseText(updated)} px over ` +
      `${updated.calibration.inliers} of ${updated.calibration.correspondences} points; saved`;
    await this.reload();
  }

  showResiduals(report) {
    const residuals = report?.residuals_px || [];
    [...this.$rows.children].forEach((tr, i) => {
      const cell = tr.lastElementChild;
      const r = residuals[i];
      cell.textContent = r === undefined ? '' : r === null ? 'behind' : r.toFixed(2);
      cell.className = report?.inlier && report.inlier[i] === false ? 'error' : 'muted';
    });
  }

  calibFailed(message) {
    this.$calibStatus.className = 'error';
    this.$calibStatus.textContent = message;
  }
}

function rmseText(camera) {
  const r = camera.calibration?.rmse_px;
  return r === null || r === undefined ? '—' : r.toFixed(2);
}
