// The page's entry: asks for a token when the server needs one, lists the sites, and opens the chosen
// one in every panel. `window.sitetwin` is the page's state, for the browser tests and for anyone
// poking at it from the console; `ready` resolves when the first full view is on screen.

import { Api, el } from './api.js';
import { Viewer } from './viewer/viewer.js';
import { MapPanel } from './panels/map.js';
import { LivePanel } from './panels/live.js';
import { HistoryPanel } from './panels/history.js';
import { CloudsPanel } from './panels/clouds.js';
import { CamerasPanel } from './panels/cameras.js';

const $status = document.getElementById('page-status');
const $select = document.getElementById('site-select');
const $origin = document.getElementById('site-origin');

const api = new Api();
const viewer = new Viewer(document.getElementById('viewer-canvas'), { hud: document.getElementById('hud') });

let resolveReady;
let rejectReady;
const state = {
  ready: new Promise((resolve, reject) => { resolveReady = resolve; rejectReady = reject; }),
  firstFullViewMs: null,
  siteId: null,
  viewer,
  live: { lastStep: null, steps: 0, connected: false },
  history: null,
  mode: 'live',
  errors: [],
};
// A test or a person looking at `ready` later must not see an unhandled rejection in the console.
state.ready.catch(() => {});
window.sitetwin = state;

function status(message) {
  state.errors.push(message);
  $status.className = 'error';
  $status.textContent = message;
}

const context = { api, viewer, state, status };
const mapPanel = new MapPanel(context);
const panels = {
  map: mapPanel,
  live: new LivePanel(context),
  history: new HistoryPanel(context),
  clouds: new CloudsPanel({ ...context, mapPanel }),
  cameras: new CamerasPanel(context),
};

// The token dialog: shown on the first 401, resolved when a token that the server accepts is entered.
const dialog = document.getElementById('token-dialog');
let tokenWanted = null;
// A 401 after the page is up (the token was revoked, or expired with the tab): ask again, then
// start over with the new one. During boot, listSites asks itself.
let booted = false;
api.onUnauthorized = () => {
  if (!booted) return;
  api.setToken('');
  askForToken('the server no longer accepts the token').then(() => location.reload());
};

function askForToken(reason) {
  if (!tokenWanted) {
    tokenWanted = new Promise((resolve) => {
      document.getElementById('token-form').addEventListener('submit', function submitted() {
        api.setToken(document.getElementById('token-input').value.trim());
        tokenWanted = null;
        document.getElementById('token-form').removeEventListener('submit', submitted);
        resolve();
      });
    });
  }
  document.getElementById('token-error').textContent = reason || '';
  if (!dialog.open) dialog.showModal();
  return tokenWanted;
}

/** The sites, asking for a token until one is accepted. */
async function listSites() {
  let reason = '';
  for (;;) {
    try {
      return await api.json('/api/v1/sites');
    } catch (e) {
      if (e.status !== 401) throw e;
      if (api.token) {
        reason = 'that token was not accepted';
        api.setToken('');
      }
      await askForToken(reason);
    }
  }
}

let current = null;

async function openSite(site) {
  current = site;
  state.siteId = site.id;
  state.mode = 'live';
  const url = new URL(location.href);
  url.searchParams.set('site', site.id);
  history.replaceState(null, '', url);
  const o = site.origin;
  $origin.textContent = o ? `origin ${o.lat.toFixed(7)}°, ${o.lon.toFixed(7)}°, h ${o.h.toFixed(2)} m (WGS84)` : 'no origin yet';
  for (const p of Object.values(panels)) p.close();
  viewer.setObjects([]);
  viewer.clearTrails();
  await Promise.all([panels.map.open(site), panels.cameras.open(site), panels.live.open(site), panels.clouds.open(site)]);
  panels.history.open(site);
}

async function boot() {
  $status.textContent = 'loading…';
  const sites = await listSites();
  $select.replaceChildren(...sites.map((s) => el('option', { value: s.id }, s.name)));
  if (sites.length === 0) {
    $status.className = 'muted';
    $status.textContent = 'No sites yet: create one with POST /api/v1/sites (or run `sitetwin demo`).';
    return;
  }
  const wanted = new URL(location.href).searchParams.get('site');
  const site = sites.find((s) => s.id === wanted) || sites[0];
  $select.value = site.id;
  $select.addEventListener('change', () => {
    const next = sites.find((s) => s.id === $select.value);
    if (next && next !== current) openSite(next).catch((e) => status(e.message));
  });
  await openSite(site);
  booted = true;
  $status.className = 'muted';
  $status.textContent = '';
}

boot().then(
  () => {
    // After the frame that shows it: the view is on screen, not only queued.
    requestAnimationFrame(() => {
      state.firstFullViewMs = performance.now();
      resolveReady();
    });
  },
  (e) => {
    status(e.message);
    rejectReady(e);
  },
);
