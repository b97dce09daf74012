// The clouds panel: upload a cloud (file input or drop onto the map) with progress, list the site's
// clouds and where they are placed, start a registration job and follow it over its events
// websocket to its result table. When a job places a cloud the server rebuilds the map; the map
// panel is asked to pick up the new version.

import { el } from '../api.js';

// Most a drop may carry at once: an accidental drop of a folder is not forty uploads.
const MAX_FILES_PER_DROP = 4;

export class CloudsPanel {
  constructor({ api, mapPanel, status }) {
    this.api = api;
    this.mapPanel = mapPanel;
    this.status = status;
    this.site = null;
    this.clouds = [];
    this.jobSocket = null;
    this.$input = document.getElementById('upload-input');
    this.$kind = document.getElementById('upload-kind');
    this.$progress = document.getElementById('upload-progress');
    this.$uploadStatus = document.getElementById('upload-status');
    this.$list = document.getElementById('cloud-list');
    this.$source = document.getElementById('registration-source');
    this.$target = document.getElementById('registration-target');
    this.$start = document.getElementById('registration-start');
    this.$jobProgress = document.getElementById('job-progress');
    this.$jobStatus = document.getElementById('job-status');
    this.$jobResult = document.getElementById('job-result');

    this.$input.addEventListener('change', () => {
      const files = [...this.$input.files];
      this.$input.value = '';
      this.uploadAll(files);
    });
    this.$start.addEventListener('click', () => this.startRegistration().catch((e) => this.jobFailed(e.message)));
    this.watchDrops(document.getElementById('stage'));
  }

  watchDrops(stage) {
    const hint = document.getElementById('drop-hint');
    let depth = 0;
    stage.addEventListener('dragenter', (e) => { if (hasFiles(e)) { depth += 1; hint.hidden = false; e.preventDefault(); } });
    stage.addEventListener('dragover', (e) => { if (hasFiles(e)) e.preventDefault(); });
    stage.addEventListener('dragleave', () => { depth = Math.max(0, depth - 1); if (depth === 0) hint.hidden = true; });
    stage.addEventListener('drop', (e) => {
      if (!hasFiles(e)) return;
      e.preventDefault();
      depth = 0;
      hint.hidden = true;
      this.uploadAll([...e.dataTransfer.files]);
    });
  }

  async open(site) {
    this.close();
    this.site = site;
    await this.reload();
  }

  close() {
    this.site = null;
    this.clouds = [];
    if (this.jobSocket) {
      this.jobSocket.onclose = null;
      this.jobSocket.close();
      this.jobSocket = null;
    }
    this.$list.replaceChildren();
    this.$jobResult.replaceChildren();
    this.$jobStatus.textContent = '';
    this.$jobProgress.hidden = true;
  }

  async reload() {
    const site = this.site;
    if (!site) return;
    const clouds = await this.api.json(`/api/v1/sites/${site.id}/clouds`);
    if (site !== this.site) return;
    this.clouds = clouds;
    this.$list.replaceChildren(...clouds.map((c) => el('tr', { dataset: { cloudId: c.id }, title: `${c.format}${c.crs ? `, CRS ${c.crs.length > 24 ? 'WKT' : c.crs}` : ''}` },
      el('td', {}, c.name), el('td', {}, c.kind), el('td', {}, c.points.toLocaleString()),
      el('td', {}, c.placement ? c.placement.via : '—'))));
    const options = (selected) => clouds.map((c) => el('option', { value: c.id, selected: c.id === selected }, `${c.name} (${c.kind})`));
    const previous = [this.$source.value, this.$target.value];
    // A fresh TLS scan onto the UAV map is the usual job: preselect it.
    const tls = clouds.filter((c) => c.kind === 'tls' && !c.placement).at(-1) || clouds.find((c) => c.kind === 'tls');
    const uav = clouds.find((c) => c.kind === 'uav');
    this.$source.replaceChildren(...options(clouds.some((c) => c.id === previous[0]) ? previous[0] : tls?.id));
    this.$target.replaceChildren(...options(clouds.some((c) => c.id === previous[1]) ? previous[1] : uav?.id));
  }

  async uploadAll(files) {
    if (!this.site || files.length === 0) return;
    if (files.length > MAX_FILES_PER_DROP) {
      this.$uploadStatus.textContent = `drop at most ${MAX_FILES_PER_DROP} files at once`;
      return;
    }
    for (const file of files) {
      const ok = await this.upload(file);
      if (!ok) break;
    }
  }

  async upload(file) {
    const site = this.site;
    const q = new URLSearchParams({ kind: this.$kind.value, name: uniqueName(file.name, this.clouds) });
    this.$progress.hidden = false;
    this.$progress.value = 0;
    this.$uploadStatus.className = 'muted';
    this.$uploadStatus.textContent = `uploading ${file.name}…`;
    try {
      const cloud = await this.api.upload(`/api/v1/sites/${site.id}/clouds?${q}`, file, (loaded, total) => {
        this.$progress.value = loaded / total;
        this.$uploadStatus.textContent = `uploading ${file.name}: ${(loaded / 1048576).toFixed(1)} of ${(total / 1048576).toFixed(1)} MiB`;
      });
      this.$progress.value = 1;
      this.$uploadStatus.textContent = `${cloud.name}: ${cloud.points.toLocaleString()} points (${cloud.format})`;
      await this.reload();
      // A georeferenced cloud is placed by its CRS alone, which may build a map version.
      this.mapPanel.refresh().catch(() => {});
      return true;
    } catch (e) {
      this.$uploadStatus.className = 'error';
      this.$uploadStatus.textContent = `${file.name}: ${e.message}`;
      return false;
    } finally {
      this.$progress.hidden = true;
    }
  }

  async startRegistration() {
    const site = this.site;
    const source = this.$source.value;
    const target = this.$target.value;
    if (!source || !target) throw new Error('upload two clouds first');
    if (source === target) throw new Error('choose two different clouds');
    const prior = {};
    const deg = Number(document.getElementById('registration-prior-deg').value);
    const m = Number(document.getElementById('registration-prior-m').value);
    if (deg > 0) prior.rot_deg = deg;
    if (m > 0) prior.trans_m = m;
    const job = await this.api.send('POST', `/api/v1/sites/${site.id}/registrations`, { source, target, prior });
    this.follow(job);
  }

  /** Follows a job over its events websocket until it ends. */
  follow(job) {
    if (this.jobSocket) {
      this.jobSocket.onclose = null;
      this.jobSocket.close();
    }
    this.$jobResult.replaceChildren();
    this.$jobProgress.hidden = false;
    this.$jobProgress.value = 0;
    this.$jobStatus.className = 'muted';
    this.$jobStatus.textContent = `${job.id}: ${job.state}`;
    const ws = new WebSocket(this.api.websocketUrl(`/api/v1/registrations/${job.id}/events`));
    this.jobSocket = ws;
    let last = job;
    ws.onmessage = (event) => {
      const e = JSON.parse(event.data);
      if (e.type === 'progress') {
        this.$jobProgress.value = e.progress;
        this.$jobStatus.textContent = `${job.id}: ${e.stage} (${Math.round(e.progress * 100)} %)`;
      } else if (e.type === 'state') {
        last = e.registration;
        this.$jobProgress.value = last.progress;
        this.$jobStatus.textContent = `${job.id}: ${last.state}${last.stage ? `, ${last.stage}` : ''}`;
      }
    };
    ws.onclose = async () => {
      this.jobSocket = null;
      // The final state is the last message; read it once more in case the socket dropped early.
      try { last = await this.api.json(`/api/v1/registrations/${job.id}`); } catch { /* keep what the socket said */ }
      this.finished(last);
    };
  }

  finished(job) {
    this.$jobProgress.hidden = true;
    if (job.state === 'succeeded') {
      this.$jobStatus.className = 'muted';
      this.$jobStatus.textContent = `${job.id}: succeeded in ${job.seconds?.toFixed(1) ?? '?'} s`;
      this.$jobResult.replaceChildren(resultTable(job.result));
      this.reload().catch(() => {});
      this.refreshMapUntilNew();
    } else if (job.state === 'queued' || job.state === 'running') {
      this.$jobStatus.textContent = `${job.id}: ${job.state} (the event stream closed; reload to follow it)`;
    } else {
      this.jobFailed(`${job.id}: ${job.state}: ${job.error || 'no reason given'}`);
      // A registration that did not converge still reports what it found.
      if (job.result) this.$jobResult.replaceChildren(resultTable(job.result));
    }
  }

  /** The map build the job asked for takes a moment: look for the new version for a minute. */
  async refreshMapUntilNew() {
    const before = this.mapPanel.version;
    for (let i = 0; i < 30 && this.site; i += 1) {
      await new Promise((r) => setTimeout(r, 2000));
      await this.mapPanel.refresh().catch(() => {});
      if (this.mapPanel.version !== before) return;
    }
  }

  jobFailed(message) {
    this.$jobProgress.hidden = true;
    this.$jobStatus.className = 'error';
    this.$jobStatus.textContent = message;
  }
}

function hasFiles(e) {
  return [...(e.dataTransfer?.types || [])].includes('Files');
}

/** The file's name without extension, made unique among the site's clouds (names are unique). */
function uniqueName(fileName, clouds) {
  const stem = fileName.replace(/\.[^.]+$/, '').replace(/[^A-Za-z0-9_.-]+/g, '_').slice(0, 60) || 'cloud';
  const taken = new Set(clouds.map((c) => c.name));
  if (!taken.has(stem)) return stem;
  for (let i = 2; ; i += 1) if (!taken.has(`${stem}_${i}`)) return `${stem}_${i}`;
}

/** The job's stage table, thresholds table and verdict. */
function resultTable(r) {
  if (!r) return el('p', { class: 'muted' }, 'no result');
  const parts = [];
  if (r.status !== undefined) parts.push(el('p', {}, `status ${JSON.stringify(r.status)}, ${r.converged ? 'converged' : 'not converged'}, voxel ${Number(r.voxel).toFixed(3)} m`));
  if (Array.isArray(r.stages)) {
    parts.push(el('table', { class: 'list' },
      el('thead', {}, el('tr', {}, el('th', {}, 'stage'), el('th', {}, 'source'), el('th', {}, 'target'), el('th', {}, 's'))),
      el('tbody', {}, ...r.stages.map((s) => el('tr', {}, el('td', {}, s.name), el('td', {}, String(s.points[0])), el('td', {}, String(s.points[1])),
        el('td', {}, s.seconds.toFixed(2)))))));
  }
  if (r.fitness) {
    parts.push(el('table', { class: 'list' },
      el('thead', {}, el('tr', {}, el('th', {}, 'threshold m'), el('th', {}, 'fitness'), el('th', {}, 'inlier RMSE m'))),
      el('tbody', {}, ...Object.keys(r.fitness).map((k) => el('tr', {}, el('td', {}, k), el('td', {}, r.fitness[k].toFixed(4)),
        el('td', {}, (r.inlier_rmse?.[k] ?? NaN).toFixed(4)))))));
  }
  if (parts.length === 0) parts.push(el('pre', {}, JSON.stringify(r, null, 1).slice(0, 2000)));
  return el('div', {}, ...parts);
}
