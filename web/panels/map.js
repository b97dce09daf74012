// The map panel: loads the site map's levels of detail into the viewer, the colour / point-size /
// measure controls, and follows new map versions (a registration that places a cloud rebuilds the
// map on the server; the page picks the new version up without a reload).

import { ApiError } from '../api.js';

const VERSION_POLL_MS = 5000;

export class MapPanel {
  constructor({ api, viewer, status }) {
    this.api = api;
    this.viewer = viewer;
    this.status = status;
    this.site = null;
    this.version = null;
    this.timer = null;
    this.loading = null;
    this.$status = document.getElementById('map-status');
    this.$measure = document.getElementById('measure-toggle');
    this.$measureResult = document.getElementById('measure-result');

    document.getElementById('color-mode').addEventListener('change', (e) => viewer.setColorMode(e.target.value));
    const size = document.getElementById('point-size');
    size.addEventListener('input', () => viewer.setPointSize(Number(size.value)));
    viewer.setPointSize(Number(size.value));
    document.getElementById('frame-all').addEventListener('click', () => viewer.frameAll());
    this.$measure.addEventListener('click', () => this.setMeasuring(this.$measure.getAttribute('aria-pressed') !== 'true'));
    viewer.on('measure', ({ distance, horizontal, vertical }) => {
      this.$measureResult.textContent = `${distance.toFixed(2)} m (horizontal ${horizontal.toFixed(2)} m, vertical ${vertical.toFixed(2)} m)`;
    });
  }

  setMeasuring(on) {
    this.$measure.setAttribute('aria-pressed', String(on));
    this.viewer.setTool(on ? 'measure' : 'navigate');
    this.$measureResult.textContent = on ? 'click two points on the map' : '';
  }

  /** Shows the site's current map; resolves once it is drawn (at once when the site has none yet). */
  async open(site) {
    this.close();
    this.site = site;
    this.viewer.setOrigin(site.origin || null);
    await this.refresh();
    this.timer = setInterval(() => this.poll(), VERSION_POLL_MS);
  }

  close() {
    clearInterval(this.timer);
    this.timer = null;
    this.site = null;
    this.version = null;
    this.viewer.clearMap();
    this.$status.textContent = '';
  }

  /** Asks for the newest version now (after a registration ends, say). */
  async refresh() {
    const site = this.site;
    if (!site) return;
    let index;
    try {
      index = await this.api.json(`/api/v1/sites/${site.id}/map/lod`);
    } catch (e) {
      if (e instanceof ApiError && e.status === 404) {
        this.$status.textContent = 'No map yet: upload a UAV cloud and register the laser scans to it.';
        return;
      }
      throw e;
    }
    if (site !== this.site || index.version === this.version) return;
    this.version = index.version;
    if (index.origin) this.viewer.setOrigin(index.origin);
    const total = index.levels.reduce((n, l) => Math.max(n, l.points), 0);
    this.$status.textContent = `map version ${index.version}: loading…`;
    const fetchLevel = (level) => this.api.arrayBuffer(`/api/v1/sites/${site.id}/map/lod/${level}?version=${index.version}`);
    this.loading = this.viewer.loadMap(index, fetchLevel, {
      onProgress: (loaded, levels) => { this.$status.textContent = `map version ${index.version}: level ${loaded} of ${levels} loaded`; },
    });
    await this.loading;
    if (site !== this.site) return;
    const s = this.viewer.stats();
    const sources = (index.sources || []).map((src) => src.kind).join(' + ');
    this.$status.textContent = `map version ${index.version} (${sources || 'no sources'}): ${s.points.toLocaleString()} of ${total.toLocaleString()} points drawn`;
  }

  async poll() {
    try {
      await this.refresh();
    } catch (e) {
      this.status(`map: ${e.message}`);
    }
  }
}
