// The live panel: the site's live websocket drives the viewer's markers and the object list. A
// dropped connection is retried with back-off (the server restarting is normal operation, not an
// error the user must reload for). Objects that left stay listed, greyed, for a minute with the
// time they were last seen.

import { el, utcText } from '../api.js';

const GONE_KEEP_S = 60;
const RETRY_MAX_MS = 10000;

export class LivePanel {
  constructor({ api, viewer, state }) {
    this.api = api;
    this.viewer = viewer;
    this.state = state; // window.sitetwin: `live` and `mode` live there for the tests and the console
    this.ws = null;
    this.site = null;
    this.retryMs = 500;
    this.retryTimer = null;
    this.seen = new Map(); // id -> {class, lastT (seen by a camera), lastStepT}
    this.$list = document.getElementById('live-list');
    this.$status = document.getElementById('live-status');
  }

  /** Connects; resolves on the first message (the snapshot), rejects if the socket cannot open. */
  open(site) {
    this.close();
    this.site = site;
    this.seen.clear();
    this.state.live = { lastStep: null, steps: 0, connected: false };
    return this.connect(true);
  }

  close() {
    this.site = null;
    clearTimeout(this.retryTimer);
    if (this.ws) {
      this.ws.onclose = null;
      this.ws.close();
      this.ws = null;
    }
    this.$list.replaceChildren();
    this.$status.textContent = '';
  }

  connect(first) {
    const site = this.site;
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(this.api.websocketUrl(`/api/v1/sites/${site.id}/live`));
      this.ws = ws;
      this.$status.textContent = 'connecting…';
      let opened = false;
      ws.onmessage = (event) => {
        if (!opened) {
          opened = true;
          this.retryMs = 500;
          this.state.live.connected = true;
          resolve();
        }
        this.onStep(JSON.parse(event.data));
      };
      ws.onclose = () => {
        this.state.live.connected = false;
        if (first && !opened) {
          // The handshake was refused (bad token, site gone): the page says so once.
          reject(new Error('the live connection was refused'));
          return;
        }
        if (this.site !== site) return;
        this.$status.textContent = `disconnected; retrying in ${(this.retryMs / 1000).toFixed(1)} s`;
        this.retryTimer = setTimeout(() => this.connect(false).catch(() => {}), this.retryMs);
        this.retryMs = Math.min(RETRY_MAX_MS, this.retryMs * 2);
      };
    });
  }

  onStep(step) {
    const objects = step.objects || [];
    this.state.live.lastStep = step;
    this.state.live.steps += 1;
    for (const o of objects) {
      const entry = this.seen.get(o.id) || { class: o.class, lastT: step.t };
      if (!o.predicted) entry.lastT = step.t;
      entry.class = o.class;
      entry.lastStepT = step.t;
      entry.object = o;
      this.seen.set(o.id, entry);
    }
    if (this.state.mode === 'live') this.viewer.setObjects(objects);
    const when = step.t ? `${utcText(step.t)} UTC` : 'no step yet';
    this.$status.textContent = `${objects.length} objects · ${when}` + (step.skipped ? ` · ${step.skipped} skipped` : '');
    this.renderList(step, objects);
  }

  renderList(step, objects) {
    const now = step.t ?? 0;
    const present = new Set(objects.map((o) => o.id));
    const rows = [];
    for (const o of objects) {
      const sigma = Math.sqrt(Math.max(0, o.covariance[0][0] + o.covariance[1][1]));
      const entry = this.seen.get(o.id);
      const ago = now - entry.lastT;
      const flags = [o.predicted && 'predicted', o.degraded && 'degraded'].filter(Boolean).join(', ');
      rows.push(el('tr', { dataset: { objectId: o.id }, class: flags ? 'flag' : undefined, title: `${o.method}${flags ? ` (${flags})` : ''}` },
        el('td', {}, o.id), el('td', {}, o.class), el('td', {}, sigma.toFixed(2)),
        el('td', {}, ago < 0.05 ? 'now' : `${ago.toFixed(1)} s ago`),
        el('td', {}, o.sources.map((s) => s.camera).join(', ') || '—')));
    }
    for (const [id, entry] of this.seen) {
      if (present.has(id)) continue;
      if (now - entry.lastStepT > GONE_KEEP_S) {
        this.seen.delete(id);
        continue;
      }
      rows.push(el('tr', { dataset: { goneId: id }, class: 'muted' },
        el('td', {}, id), el('td', {}, entry.class), el('td', {}, '—'), el('td', {}, `left ${utcText(entry.lastT).slice(11)}`), el('td', {}, '')));
    }
    this.$list.replaceChildren(...rows);
  }
}
