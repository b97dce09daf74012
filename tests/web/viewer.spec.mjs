// The viewer page in headless chromium, checked against the server's own API: run by
// tests/web_viewer.rs (or by hand against `sitetwin demo`) as
//
//   node tests/web/viewer.spec.mjs '{"url":"http://127.0.0.1:8080", ...}'
//
// with one JSON argument:
//   url            the server (authentication off)
//   site           the site to open with ?site= (default: the page's first)
//   historyFrom    unix seconds before the stored history starts (default: 10 minutes ago)
//   uploadFile     a small point-cloud file to upload through the page; uploadPoints its point count
//   authUrl, token a server over the same data with tokens on, and a viewer token for it
//   screenshots    a folder for the screenshots
//   chromium       the browser executable (default SITETWIN_CHROMIUM or /usr/bin/chromium)
//
// Each check is run even when an earlier one failed (each fails with its own message). The last
// line of stdout is JSON: {checks: [{name, ok, detail}], screenshots: [paths], figures: {...}};
// the exit status is 0 only when every check that ran passed. A check whose input was not given
// is not run and not listed.
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { launchChromium, waitReady } from './browser.mjs';

const cfg = JSON.parse(process.argv[2] || '{}');
if (!cfg.url) {
  console.error('usage: node viewer.spec.mjs \'{"url":"http://127.0.0.1:PORT", ...}\' (see the header of this file)');
  process.exit(2);
}
const PATIENCE_MS = 30_000;
/** How far a marker may sit from its stored position (the contract's 1 mm). */
const POSITION_TOLERANCE_M = 0.001;
/** Two colours differ when their channels differ by more than this in sum (SwiftShader is exact, JPEG-like noise is not expected). */
const COLOUR_DIFF = 30;

const checks = [];
const screenshots = [];
const figures = {};
const log = (...a) => console.error('[viewer.spec]', ...a);

async function check(name, body) {
  const started = Date.now();
  try {
    const detail = await body();
    checks.push({ name, ok: true, detail: detail ?? '' });
    log(`ok   ${name} (${Date.now() - started} ms) ${detail ?? ''}`);
  } catch (e) {
    checks.push({ name, ok: false, detail: e && e.message ? e.message : String(e) });
    log(`FAIL ${name}: ${e && e.message ? e.message : e}`);
  }
}

/** A check that needs the page's first full view: failed at once, not after its timeouts, when there was none. */
async function checkWhenReady(ready, name, body) {
  await check(name, async () => {
    must(ready.ok, `not run: ${ready.why}`);
    return body();
  });
}

function must(condition, message) {
  if (!condition) throw new Error(message);
}

async function getJson(base, path, token) {
  const r = await fetch(base + path, { headers: token ? { Authorization: `Bearer ${token}` } : {} });
  const text = await r.text();
  must(r.ok, `GET ${path}: ${r.status} ${text.slice(0, 300)}`);
  return JSON.parse(text);
}

/** Every stored position of `oid` in [from, to], walking the pages. */
async function trajectory(oid, from, to) {
  const points = [];
  let cursor = null;
  do {
    const page = await getJson(cfg.url, `/api/v1/objects/${oid}/trajectory?from=${from}&to=${to}&limit=10000${cursor ? `&cursor=${cursor}` : ''}`);
    points.push(...page.points);
    cursor = page.next_cursor;
  } while (cursor);
  return points;
}

/** The contract's history position: linear between the bracketing stored samples; null outside them or across a gap > 2 s. */
function storedPositionAt(points, t) {
  for (let i = 0; i < points.length; i++) {
    const b = points[i];
    if (b.t === t) return b.position;
    if (b.t > t) {
      if (i === 0) return null;
      const a = points[i - 1];
      if (b.t - a.t > 2) return null;
      const w = (t - a.t) / (b.t - a.t);
      return a.position.map((v, k) => v + w * (b.position[k] - v));
    }
  }
  return null;
}

const distance = (p, q) => Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
const isoSeconds = (unix) => new Date(Math.floor(unix) * 1000).toISOString().slice(0, 19);

/** In the page: the WebGL canvas copied into a 2D canvas (it is drawn with preserveDrawingBuffer). */
function canvasPixelsInPage() {
  window.__sitetwinPixels = () => {
    const c = document.getElementById('viewer-canvas');
    const copy = document.createElement('canvas');
    copy.width = c.width;
    copy.height = c.height;
    const g = copy.getContext('2d', { willReadFrequently: true });
    g.drawImage(c, 0, 0);
    return { w: c.width, h: c.height, scale: c.width / c.clientWidth, data: g.getImageData(0, 0, c.width, c.height).data };
  };
}

/** The canvas's most common colour and the share of pixels that differ from it. */
async function canvasCoverage(page) {
  return page.evaluate((limit) => {
    const { w, h, data } = window.__sitetwinPixels();
    const counts = new Map();
    for (let i = 0; i < data.length; i += 4) {
      const key = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
      counts.set(key, (counts.get(key) || 0) + 1);
    }
    let background = 0;
    let most = -1;
    for (const [key, n] of counts) if (n > most) [background, most] = [key, n];
    const bg = [background >> 16, (background >> 8) & 255, background & 255];
    let differing = 0;
    for (let i = 0; i < data.length; i += 4) {
      if (Math.abs(data[i] - bg[0]) + Math.abs(data[i + 1] - bg[1]) + Math.abs(data[i + 2] - bg[2]) > limit) differing++;
    }
    return { background: bg, share: differing / (w * h), colours: counts.size, width: w, height: h };
  }, COLOUR_DIFF);
}

/** RGB of the (2r+1)² device pixels around CSS point [x, y] of the canvas. */
async function patchAt(page, [x, y], r = 3) {
  return page.evaluate(
    ({ x, y, r }) => {
      const { w, h, scale, data } = window.__sitetwinPixels();
      const cx = Math.round(x * scale);
      const cy = Math.round(y * scale);
      const out = [];
      for (let dy = -r; dy <= r; dy++) {
        for (let dx = -r; dx <= r; dx++) {
          const px = Math.min(w - 1, Math.max(0, cx + dx));
          const py = Math.min(h - 1, Math.max(0, cy + dy));
          const i = (py * w + px) * 4;
          out.push([data[i], data[i + 1], data[i + 2]]);
        }
      }
      return out;
    },
    { x, y, r },
  );
}

const colourDiff = (a, b) => Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]) + Math.abs(a[2] - b[2]);

/** Clicks a button as the DOM does: live lists reflow every step, so a pointer click could land beside it. */
async function press(page, selector) {
  await page.locator(selector).evaluate((el) => el.click());
}

/** Opens the collapsed sections (`<details>`) around an element by clicking their summaries, outermost first, as a person would. */
async function reveal(page, selector) {
  const marks = await page.locator(selector).evaluate((el) => {
    const closed = [];
    for (let d = el.closest('details'); d; d = d.parentElement && d.parentElement.closest('details')) if (!d.open) closed.unshift(d);
    return closed.map((d) => {
      const mark = `${Date.now()}-${Math.random()}`;
      d.querySelector(':scope > summary').dataset.reveal = mark;
      return mark;
    });
  });
  for (const mark of marks) await page.click(`summary[data-reveal="${mark}"]`);
}

async function shoot(page, name) {
  if (!cfg.screenshots) return;
  const path = join(cfg.screenshots, `${name}.png`);
  try {
    await page.screenshot({ path, timeout: 20_000 });
  } catch (e) {
    // A page redrawing a large map in software GL on every live step can starve the compositor;
    // the canvas's own pixels still show what the viewer drew.
    const png = await page.evaluate(() => document.getElementById('viewer-canvas').toDataURL('image/png')).catch(() => null);
    const why = e.message.split('\n')[0];
    if (!png) {
      (figures.screenshotErrors ||= []).push(`${name}: ${why}`);
      return;
    }
    writeFileSync(path, Buffer.from(png.slice(png.indexOf(',') + 1), 'base64'));
    (figures.screenshotErrors ||= []).push(`${name}: ${why}; wrote the canvas alone instead`);
  }
  screenshots.push(path);
}

/** Console errors and uncaught exceptions of a page, each with the phase it happened in. */
function collectErrors(page, phase, ignore = () => false) {
  const errors = [];
  page.on('console', (m) => {
    // A failed resource's message does not name it; its location does.
    const where = m.location() && m.location().url ? ` (${m.location().url})` : '';
    if (m.type() === 'error' && !ignore(m.text())) errors.push(`[${phase.now}] console: ${m.text()}${where}`);
  });
  page.on('pageerror', (e) => errors.push(`[${phase.now}] uncaught: ${e.message}`));
  return errors;
}

async function viewerPage(browser) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  page.setDefaultTimeout(PATIENCE_MS);
  const phase = { now: 'load' };
  const errors = collectErrors(page, phase);
  await page.addInitScript(canvasPixelsInPage);
  const started = Date.now();
  const ready = { ok: false, why: 'the page never became ready' };
  await check('page loads and window.sitetwin.ready resolves', async () => {
    await page.goto(cfg.url + (cfg.site ? `/?site=${encodeURIComponent(cfg.site)}` : '/'));
    const { firstFullViewMs, stats } = await waitReady(page, PATIENCE_MS);
    figures.firstFullViewMs = firstFullViewMs;
    figures.stats = stats;
    const state = await page.evaluate(() => ({
      siteId: window.sitetwin.siteId,
      mode: window.sitetwin.mode,
      options: [...document.querySelectorAll('#site-select option')].map((o) => o.value),
    }));
    if (cfg.site) must(state.siteId === cfg.site, `?site=${cfg.site} selected site ${state.siteId}`);
    must(state.options.includes(state.siteId), `#site-select does not list the selected site ${state.siteId} (options ${state.options.join(', ')})`);
    must(state.mode === 'live', `mode is ${state.mode} after load, not live`);
    must(typeof firstFullViewMs === 'number' && firstFullViewMs > 0, `firstFullViewMs is ${firstFullViewMs}`);
    must(stats.points > 0, `the viewer drew no map points: ${JSON.stringify(stats)}`);
    must(stats.drawnLevel === stats.levels - 1, `the map is drawn at level ${stats.drawnLevel}, not its finest (${stats.levels - 1}): ${JSON.stringify(stats)}`);
    ready.ok = true;
    return `first full view at ${firstFullViewMs.toFixed(0)} ms (${Date.now() - started} ms with navigation), ${stats.points} points, level ${stats.drawnLevel}`;
  });

  phase.now = 'live';
  await checkWhenReady(ready, 'the canvas is not blank', async () => {
    const c = await canvasCoverage(page);
    figures.canvas = c;
    must(c.share >= 0.05, `only ${(100 * c.share).toFixed(2)}% of the ${c.width}×${c.height} canvas pixels differ from its background rgb(${c.background})`);
    return `${(100 * c.share).toFixed(1)}% of pixels differ from the background rgb(${c.background}); ${c.colours} colours`;
  });

  await checkWhenReady(ready, 'live markers match the live API within a step', async () => {
    // A fresh websocket of our own in the page, and the page's state sampled while both run.
    const run = await page.evaluate(async (ms) => {
      const s = window.sitetwin;
      const api = new Map();
      const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/api/v1/sites/${s.siteId}/live`);
      ws.onmessage = (e) => {
        const m = JSON.parse(e.data);
        api.set(m.seq, m.objects.length);
      };
      await new Promise((resolve, reject) => {
        ws.onopen = resolve;
        ws.onerror = () => reject(new Error('the test websocket did not open'));
      });
      const samples = [];
      const end = performance.now() + ms;
      while (performance.now() < end) {
        const step = s.live.lastStep;
        samples.push({
          seq: step ? step.seq : null,
          stepObjects: step ? step.objects.length : null,
          drawn: s.viewer.objects().length,
          listed: document.querySelectorAll('#live-list [data-object-id]').length,
        });
        await new Promise((r) => setTimeout(r, 80));
      }
      ws.close();
      return { api: [...api.entries()], samples, steps: s.live.steps };
    }, 4000);
    const api = new Map(run.api);
    figures.live = { apiSteps: api.size, samples: run.samples.length, pageSteps: run.steps };
    let compared = 0;
    let nonEmpty = 0;
    const seqs = new Set();
    const bad = [];
    for (const x of run.samples) {
      if (x.seq == null) continue;
      seqs.add(x.seq);
      const near = [x.seq - 1, x.seq, x.seq + 1].filter((q) => api.has(q)).map((q) => api.get(q));
      if (near.length === 0) continue;
      compared++;
      if (x.drawn > 0) nonEmpty++;
      if (!near.includes(x.drawn) || !near.includes(x.listed)) bad.push(`page at seq ${x.seq}: ${x.drawn} drawn, ${x.listed} listed; API around it: ${near.join('/')}`);
    }
    must(seqs.size >= 2, `the page's live step did not advance in 4 s (seqs seen: ${[...seqs].join(', ') || 'none'}); is the live websocket connected?`);
    must(compared >= 5, `only ${compared} page samples had an API step within one seq (API seqs ${[...api.keys()].slice(0, 8).join(', ')}…, page seqs ${[...seqs].slice(0, 8).join(', ')}…)`);
    must(nonEmpty > 0, 'every compared sample had no drawn markers: the site has live objects, so markers should show');
    must(bad.length === 0, `${bad.length} of ${compared} samples differ from the live API: ${bad.slice(0, 5).join('; ')}`);
    return `${compared} samples over ${seqs.size} page steps matched the live API (${api.size} API steps seen)`;
  });
  await shoot(page, 'live');

  phase.now = 'history';
  const historyFrom = Math.floor(cfg.historyFrom ?? Date.now() / 1000 - 600);
  const loadedAt = Date.now() / 1000;
  await checkWhenReady(ready, 'the history slider moves a marker to its stored position', async () => {
    const historyTo = Math.ceil(loadedAt) + 1;
    await reveal(page, '#history-slider');
    await page.evaluate(
      ([from, to]) => {
        for (const [id, value] of [['history-from', from], ['history-to', to]]) {
          const input = document.getElementById(id);
          input.value = value;
          input.dispatchEvent(new Event('input', { bubbles: true }));
          input.dispatchEvent(new Event('change', { bubbles: true }));
        }
      },
      [isoSeconds(historyFrom), isoSeconds(historyTo)],
    );
    await press(page, '#history-load');
    await page.waitForFunction(() => window.sitetwin.mode === 'history', null, { timeout: PATIENCE_MS }).catch(() => {
      throw new Error('mode did not switch to history after #history-load');
    });
    const summary = await page.textContent('#history-time');
    must(/positions \(([^)]+) smoothed\)/.test(summary), `the history summary does not say how many positions are smoothed: ${summary}`);
    // The object with the most stored positions; a sample time well before the page loaded (so
    // the page and this script saw the same samples: the server revises a stored position with its
    // smoothed one about 1.5 smoothing lags, 3 s, after it) with stored neighbours on both sides.
    const list = await getJson(cfg.url, `/api/v1/sites/${cfg.site || (await page.evaluate(() => window.sitetwin.siteId))}/objects?from=${historyFrom}&to=${historyTo}&limit=1000`);
    must(list.objects.length > 0, `the API has no objects stored between ${historyFrom} and ${historyTo}`);
    let chosen = null;
    for (const o of list.objects) {
      const points = (await trajectory(o.id, historyFrom, historyTo)).filter((p) => p.t < loadedAt - 6);
      if (points.length >= 3 && (!chosen || points.length > chosen.points.length)) chosen = { id: o.id, points };
    }
    must(chosen, 'no stored object has three positions before the page loaded its history');
    const i = Math.floor(chosen.points.length / 2);
    const setSlider = (t) =>
      page.evaluate((t) => {
        const slider = document.getElementById('history-slider');
        slider.value = String(t);
        slider.dispatchEvent(new Event('input', { bubbles: true }));
        return new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(() => resolve(Number(slider.value)))));
      }, t);
    const t = await setSlider(chosen.points[i].t);
    const expected = storedPositionAt(chosen.points, t);
    must(expected, `slider value ${t} (asked ${chosen.points[i].t}) is outside object ${chosen.id}'s stored samples`);
    const drawn = await page.evaluate((id) => window.sitetwin.viewer.objects().find((o) => o.id === id), chosen.id);
    must(drawn, `object ${chosen.id} is not among the drawn objects at slider time ${t}`);
    const off = distance(drawn.position, expected);
    must(off <= POSITION_TOLERANCE_M, `object ${chosen.id} drawn at ${drawn.position.map((v) => v.toFixed(4))}, stored ${expected.map((v) => v.toFixed(4))} at t=${t}: ${(off * 1000).toFixed(2)} mm off`);
    const xy = await page.evaluate((p) => window.sitetwin.viewer.project(p), expected);
    const size = await page.evaluate(() => {
      const c = document.getElementById('viewer-canvas');
      return [c.clientWidth, c.clientHeight];
    });
    must(xy && xy[0] >= 0 && xy[1] >= 0 && xy[0] < size[0] && xy[1] < size[1], `project(${expected.map((v) => v.toFixed(2))}) = ${JSON.stringify(xy)}, outside the ${size[0]}×${size[1]} canvas`);
    const withMarker = await patchAt(page, xy);
    await shoot(page, 'history');
    // The same spot with the marker gone: a second before the object's first sample it is hidden.
    const before = chosen.points[0].t - 1;
    must(before >= historyFrom, `object ${chosen.id} was first stored at ${chosen.points[0].t}, too close to the range start ${historyFrom}`);
    await setSlider(before);
    const hidden = await page.evaluate((id) => window.sitetwin.viewer.objects().find((o) => o.id === id), chosen.id);
    must(!hidden, `object ${chosen.id} is still drawn at ${before}, a second before its first stored sample`);
    const xyAfter = await page.evaluate((p) => window.sitetwin.viewer.project(p), expected);
    const without = await patchAt(page, xyAfter);
    const changed = withMarker.filter((c, k) => colourDiff(c, without[k]) > COLOUR_DIFF).length;
    const background = figures.canvas ? figures.canvas.background : null;
    const notBackground = background ? withMarker.filter((c) => colourDiff(c, background) > COLOUR_DIFF).length : withMarker.length;
    must(changed >= 4, `the pixels around project(position) = ${xy.map((v) => v.toFixed(1))} barely change when the marker is hidden (${changed} of ${withMarker.length} differ): no marker is drawn there`);
    must(notBackground >= 4, `the pixels around the marker are the background colour (${notBackground} of ${withMarker.length} differ from it)`);
    figures.history = { object: chosen.id, t, position: expected, offMm: off * 1000, pixel: xy, changedPixels: changed };
    return `object ${chosen.id} at t=${t}: ${(off * 1000).toFixed(3)} mm from its stored position, ${changed}/${withMarker.length} px around (${xy.map((v) => v.toFixed(0))}) change when it is hidden`;
  });

  await checkWhenReady(ready, 'the exports hold the loaded history as the API serves it', async () => {
    const id = figures.history && figures.history.object;
    must(id, 'the history check found no object to look for in the export');
    const range = await page.evaluate(() => [document.getElementById('history-slider').min, document.getElementById('history-slider').max].map(Number));
    // The range may end after now, and the site is live: compare what was stored well before it,
    // and before the page loaded it: the server revises a stored position with its smoothed one
    // about 3 s after it (1.5 smoothing lags), so a newer one may have changed since.
    const settled = Math.min(Date.now() / 1000 - 2, loadedAt - 6);
    const stored = (await trajectory(id, range[0], range[1])).filter((p) => p.t < settled);
    must(stored.length > 0, `object ${id} has no stored positions in the loaded range`);
    for (const [button, format] of [['#export-geojson', 'geojson'], ['#export-mfjson', 'mfjson']]) {
      const [download] = await Promise.all([page.waitForEvent('download', { timeout: PATIENCE_MS }), press(page, button)]);
      const doc = JSON.parse(readFileSync(await download.path(), 'utf8'));
      must(doc.type === 'FeatureCollection' && Array.isArray(doc.features), `${format}: not a FeatureCollection`);
      const feature = doc.features.find((f) => f.id === id);
      must(feature, `${format}: object ${id} is missing from the ${doc.features.length} exported features`);
      const coords = format === 'geojson' ? (feature.geometry.type === 'Point' ? [feature.geometry.coordinates] : feature.geometry.coordinates) : feature.temporalGeometry.coordinates;
      must(coords.length >= stored.length, `${format}: object ${id} exported with ${coords.length} positions, the API stores ${stored.length} in the range`);
      stored.forEach((p, k) => {
        const [lon, lat] = coords[k];
        must(Math.abs(lon - p.wgs84.lon) < 1e-9 && Math.abs(lat - p.wgs84.lat) < 1e-9, `${format}: position ${k} is ${lon}, ${lat}, stored ${p.wgs84.lon}, ${p.wgs84.lat}`);
      });
    }
    return `object ${id}: ${stored.length} positions in both exports`;
  });

  await checkWhenReady(ready, '#history-live goes back to live', async () => {
    await press(page, '#history-live');
    await page.waitForFunction(() => window.sitetwin.mode === 'live', null, { timeout: 10_000 }).catch(() => {
      throw new Error('mode stayed history after #history-live');
    });
  });

  phase.now = 'tools';
  await checkWhenReady(ready, 'the measure tool gives the distance between two picked map points', async () => {
    const box = await page.locator('#viewer-canvas').boundingBox();
    // Two spots on the map near the middle of the view (the map is framed there).
    const spots = [[0.42, 0.55], [0.6, 0.62]].map(([fx, fy]) => [box.x + box.width * fx, box.y + box.height * fy]);
    const picked = await page.evaluate((spots) => spots.map(([x, y]) => window.sitetwin.viewer.pick(x, y)), spots);
    must(picked.every(Boolean), `no map point under ${JSON.stringify(spots)}`);
    await press(page, '#measure-toggle');
    for (const [x, y] of spots) await page.mouse.click(x, y);
    const text = await page.waitForFunction(() => /^[\d.]+ m/.test(document.getElementById('measure-result').textContent), null, { timeout: 10_000 })
      .then(() => page.textContent('#measure-result'))
      .catch(() => { throw new Error('#measure-result shows no distance after two clicks on the map'); });
    await press(page, '#measure-toggle');
    const shown = Number(text.split(' ')[0]);
    const expected = distance(picked[0].position, picked[1].position);
    must(Math.abs(shown - expected) < 0.01, `the tool says ${shown} m, the picked points are ${expected.toFixed(3)} m apart`);
    return `${text}`;
  });

  await checkWhenReady(ready, 'clicking a camera shows its field of view on the map', async () => {
    await reveal(page, '#camera-list');
    const grid = () => page.evaluate(() => {
      const { w, h, data } = window.__sitetwinPixels();
      const out = [];
      for (let y = 4; y < h; y += 8) for (let x = 4; x < w; x += 8) { const i = (y * w + x) * 4; out.push(data[i], data[i + 1], data[i + 2]); }
      return out;
    });
    const before = await grid();
    // The exact view (the server's march of the footprint's nodes, occlusion included) follows the
    // height-grid footprint; the picture is compared once it has been drawn.
    const answered = page.waitForResponse((r) => r.url().includes('/view?'), { timeout: 15_000 })
      .catch(() => { throw new Error('clicking a camera asked the server for no view of it'); });
    await page.locator('#camera-list [data-camera-id]').first().click();
    const viewResponse = await answered;
    must(viewResponse.status() === 200, `the camera view answered ${viewResponse.status()}: ${await viewResponse.text()}`);
    const view = await viewResponse.json();
    must(view.corners && view.samples.length === view.cols * view.rows && view.hits > 0, `the camera view hits nothing: ${view.hits} of ${view.samples.length}`);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const after = await grid();
    let changed = 0;
    for (let i = 0; i < before.length; i += 3) if (colourDiff(before.slice(i, i + 3), after.slice(i, i + 3)) > COLOUR_DIFF) changed++;
    const share = changed / (before.length / 3);
    // Live markers move between the two frames too, but they cover far less than this.
    must(share > 0.02, `only ${(share * 100).toFixed(2)} % of the canvas changed when the camera was clicked: no field of view drawn`);
    await shoot(page, 'camera-fov');
    return `${(share * 100).toFixed(1)} % of the canvas covered by the field of view; the server's view hits the map at ${view.hits} of its ${view.samples.length} nodes`;
  });

  phase.now = 'upload';
  if (cfg.uploadFile) {
    await checkWhenReady(ready, 'an upload through the page creates a cloud', async () => {
      const rows = () => page.evaluate(() => [...document.querySelectorAll('#cloud-list [data-cloud-id]')].map((e) => e.dataset.cloudId));
      const before = new Set(await rows());
      const siteId = await page.evaluate(() => window.sitetwin.siteId);
      await reveal(page, '#upload-kind');
      await page.selectOption('#upload-kind', 'other');
      await page.setInputFiles('#upload-input', cfg.uploadFile);
      const added = await page
        .waitForFunction((known) => [...document.querySelectorAll('#cloud-list [data-cloud-id]')].map((e) => e.dataset.cloudId).find((id) => !known.includes(id)), [...before], { timeout: PATIENCE_MS })
        .then((h) => h.jsonValue())
        .catch(() => {
          throw new Error(`no new [data-cloud-id] row in #cloud-list within ${PATIENCE_MS} ms of choosing ${cfg.uploadFile}`);
        });
      const clouds = await getJson(cfg.url, `/api/v1/sites/${siteId}/clouds`);
      const cloud = clouds.find((c) => c.id === added);
      must(cloud, `#cloud-list shows ${added}, which GET /api/v1/sites/${siteId}/clouds does not have`);
      if (cfg.uploadPoints) must(cloud.points === cfg.uploadPoints, `cloud ${added} has ${cloud.points} points, the file ${cfg.uploadPoints}`);
      figures.upload = { cloud: added, points: cloud.points, kind: cloud.kind };
      await shoot(page, 'upload');
      return `cloud ${added} (${cloud.points} points, kind ${cloud.kind})`;
    });
  }

  phase.now = 'registration';
  if (figures.upload) {
    await checkWhenReady(ready, 'a registration started from the page is followed to its end', async () => {
      await reveal(page, '#registration-start');
      await page.selectOption('#registration-source', figures.upload.cloud);
      const target = await page.evaluate((source) => [...document.querySelectorAll('#registration-target option')].map((o) => o.value).find((v) => v !== source), figures.upload.cloud);
      must(target, 'no other cloud to register onto');
      await page.selectOption('#registration-target', target);
      await press(page, '#registration-start');
      const text = await page
        .waitForFunction(() => /: (succeeded|failed|cancelled)/.test(document.getElementById('job-status').textContent), null, { timeout: 120_000 })
        .then(() => page.textContent('#job-status'))
        .catch(async () => {
          throw new Error(`#job-status never showed the job's end: "${await page.textContent('#job-status')}"`);
        });
      const id = text.split(':')[0].trim();
      const job = await getJson(cfg.url, `/api/v1/registrations/${id}`);
      must(text.includes(job.state), `#job-status says "${text}", the API has the job ${job.state}`);
      must(job.source === figures.upload.cloud && job.target === target, `the job registers ${job.source} onto ${job.target}, not what the page chose`);
      if (job.state === 'failed') must(text.includes(job.error || 'no reason given'), `the page does not give the job's reason: "${text}" vs "${job.error}"`);
      return `${id} ${job.state}${job.error ? ` (${job.error.slice(0, 80)})` : ''}`;
    });
  }

  phase.now = 'calibration';
  await checkWhenReady(ready, 'the calibration helper runs on the server and shows its reprojection errors', async () => {
    await reveal(page, '#camera-list');
    await page.locator('#camera-list [data-camera-id] button').first().evaluate((b) => b.click());
    const rows = await page.locator('#calib-rows tr').count();
    must(rows >= 4, `the calibration table has ${rows} rows; the camera's correspondences should fill it`);
    await press(page, '#calib-run');
    const status = await page
      .waitForFunction(() => /calibrated|error|refused|incomplete|at least/.test(document.getElementById('calib-status').textContent), null, { timeout: PATIENCE_MS })
      .then(() => page.textContent('#calib-status'));
    must(status.startsWith('calibrated'), `the calibration did not run: "${status}"`);
    const cameraId = await page.locator('#camera-list tr.selected').getAttribute('data-camera-id');
    const camera = await getJson(cfg.url, `/api/v1/cameras/${cameraId}`);
    must(camera.calibration.source === 'correspondences', `the camera's pose came from ${camera.calibration.source}, not the page's calibration`);
    must(status.includes(camera.calibration.rmse_px.toFixed(2)), `the page says "${status}", the API's RMSE is ${camera.calibration.rmse_px}`);
    const shown = await page.evaluate(() => [...document.querySelectorAll('#calib-rows tr')].map((tr) => Number(tr.lastElementChild.textContent)));
    camera.calibration.residuals_px.forEach((r, k) => must(Math.abs(shown[k] - r) < 0.006, `row ${k + 1} shows ${shown[k]} px, the API ${r}`));
    await press(page, '#calib-close');
    return `${status}`;
  });

  await check('no console errors on the page', async () => {
    const caught = await page.evaluate(() => window.sitetwin && window.sitetwin.errors).catch(() => null);
    const all = [...errors, ...(caught || []).map((e) => `[page] sitetwin.errors: ${e}`)];
    must(all.length === 0, `${all.length} errors: ${all.slice(0, 8).join(' | ')}`);
  });
  await context.close();
}

async function authPage(browser) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  page.setDefaultTimeout(PATIENCE_MS);
  const phase = { now: 'before the token' };
  // Chromium logs every 401 answer as a console error; those are the page asking for a token.
  const errors = collectErrors(page, phase, (text) => phase.now === 'before the token' && /status of 401/.test(text));
  const sockets = [];
  page.on('websocket', (ws) => {
    const entry = { url: ws.url(), frames: 0 };
    ws.on('framereceived', () => entry.frames++);
    sockets.push(entry);
  });
  let unauthorised = 0;
  page.on('response', (r) => {
    if (r.status() === 401) unauthorised++;
  });
  const ready = { ok: false, why: 'the page did not load the site with the token' };
  await check('auth: the page asks for a token and loads the site with it', async () => {
    await page.goto(cfg.authUrl + '/');
    await page.waitForSelector('#token-dialog', { state: 'visible', timeout: PATIENCE_MS }).catch(() => {
      throw new Error('#token-dialog did not show on a server that answers 401');
    });
    await page.fill('#token-input', cfg.token);
    phase.now = 'after the token';
    await press(page, '#token-submit');
    const { stats } = await waitReady(page, PATIENCE_MS);
    const siteId = await page.evaluate(() => window.sitetwin.siteId);
    if (cfg.site) must(siteId === cfg.site, `the page opened site ${siteId}, not ${cfg.site}`);
    must(stats.points > 0, `no map points drawn with the token: ${JSON.stringify(stats)}`);
    must(!(await page.isVisible('#token-dialog')), '#token-dialog is still shown after the token was accepted');
    ready.ok = true;
    return `site ${siteId}, ${stats.points} points`;
  });
  await checkWhenReady(ready, 'auth: the live websocket passes access_token', async () => {
    const live = () => sockets.filter((s) => /\/live(\?|$)/.test(s.url));
    await page.waitForFunction(() => window.sitetwin.live.steps > 0, null, { timeout: PATIENCE_MS }).catch(() => null);
    const open = live();
    must(open.length > 0, `no live websocket was opened (websockets: ${sockets.map((s) => s.url).join(', ') || 'none'})`);
    const withToken = open.filter((s) => new URL(s.url).searchParams.get('access_token') === cfg.token);
    must(withToken.length > 0, `the live websocket URL carries no access_token=<the token>: ${open.map((s) => s.url.replace(cfg.token, '<token>')).join(', ')}`);
    must(withToken.some((s) => s.frames > 0), 'the live websocket with the token received no message');
    return `${withToken.length} live websocket(s) with access_token, ${withToken.reduce((n, s) => n + s.frames, 0)} messages`;
  });
  await checkWhenReady(ready, 'auth: a reload in the same session does not ask again', async () => {
    unauthorised = 0;
    phase.now = 'reload';
    await page.reload();
    await waitReady(page, PATIENCE_MS);
    must(!(await page.isVisible('#token-dialog')), '#token-dialog shows again after a reload in the same session');
    must(unauthorised === 0, `${unauthorised} requests were answered 401 after the reload: the token was not kept for the session`);
    await shoot(page, 'auth-reload');
  });
  await check('auth: no console errors besides the first 401s', async () => {
    must(errors.length === 0, `${errors.length} errors: ${errors.slice(0, 8).join(' | ')}`);
  });
  await context.close();
}

if (cfg.screenshots) mkdirSync(cfg.screenshots, { recursive: true });
let browser;
try {
  browser = await launchChromium(cfg.chromium);
} catch (e) {
  checks.push({ name: 'chromium starts', ok: false, detail: e.message });
}
if (browser) {
  await viewerPage(browser);
  if (cfg.authUrl && cfg.token) await authPage(browser);
  await browser.close();
}
console.log(JSON.stringify({ checks, screenshots, figures }));
process.exit(checks.every((c) => c.ok) ? 0 : 1);
