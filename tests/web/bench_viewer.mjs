// The page-load benchmark (not a test; run by scripts/bench_viewer.sh): waits until the server's
// first site has live objects, then loads the viewer RUNS times, each in a fresh browser context (no
// cache, no session), and prints window.sitetwin.firstFullViewMs of each load — performance.now()
// when the first full view is on screen, i.e. milliseconds since navigation start — with the
// median and p90, and the points drawn. It asserts nothing.
//
//   node tests/web/bench_viewer.mjs URL [RUNS=10] [WAIT_SECONDS=1800]
import { launchChromium, waitReady } from './browser.mjs';

const [url, runsArg, waitArg] = process.argv.slice(2);
if (!url) {
  console.error('usage: node tests/web/bench_viewer.mjs URL [RUNS=10] [WAIT_SECONDS=1800]');
  process.exit(2);
}
const runs = Number(runsArg || 10);
const waitSeconds = Number(waitArg || 1800);
if (!(Number.isInteger(runs) && runs > 0) || !(waitSeconds > 0)) {
  console.error(`RUNS must be a positive integer and WAIT_SECONDS positive, got ${runsArg} and ${waitArg}`);
  process.exit(2);
}

async function json(path) {
  const r = await fetch(url + path);
  if (!r.ok) throw new Error(`GET ${path}: ${r.status}`);
  return r.json();
}

/** The first site, once it has objects seen in the last two seconds (the demo seeds for minutes on a fresh data dir). */
async function siteWithLiveObjects() {
  const deadline = Date.now() + waitSeconds * 1000;
  let last = 'the server did not answer';
  while (Date.now() < deadline) {
    try {
      const sites = await json('/api/v1/sites');
      if (sites.length) {
        const now = await json(`/api/v1/sites/${sites[0].id}/objects?at=${Date.now() / 1000}`);
        if (now.objects.length) return { site: sites[0], objects: now.objects.length };
        last = `site ${sites[0].name} has no live objects yet`;
      } else {
        last = 'no site yet';
      }
    } catch (e) {
      last = e.message;
    }
    await new Promise((r) => setTimeout(r, 1000));
  }
  throw new Error(`not ready after ${waitSeconds} s: ${last}`);
}

const quantile = (sorted, q) => sorted[Math.max(0, Math.ceil(q * sorted.length) - 1)];

const { site, objects } = await siteWithLiveObjects();
console.log(`site ${site.name} (${site.id}) with ${objects} live objects; ${runs} page loads of ${url}/`);
const browser = await launchChromium();
const times = [];
let stats = null;
for (let i = 1; i <= runs; i++) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  await page.goto(`${url}/`);
  const view = await waitReady(page, 60_000);
  times.push(view.firstFullViewMs);
  stats = view.stats;
  console.log(`load ${String(i).padStart(2)}: first full view ${view.firstFullViewMs.toFixed(0).padStart(5)} ms, ${view.stats.points} points at level ${view.stats.drawnLevel} (finest ${view.stats.levels - 1})`);
  await context.close();
}
await browser.close();
const sorted = [...times].sort((a, b) => a - b);
console.log(
  `first full view: median ${quantile(sorted, 0.5).toFixed(0)} ms, p90 ${quantile(sorted, 0.9).toFixed(0)} ms, min ${sorted[0].toFixed(0)} ms, max ${sorted[sorted.length - 1].toFixed(0)} ms over ${runs} loads (target ≤ 2000 ms); ${stats.points} points drawn`,
);
