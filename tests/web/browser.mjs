// Launching Debian's chromium for the browser tests and the page-load benchmark, and waiting for the
// page's first full view. playwright-core never downloads a browser: the executable is the system's
// (SITETWIN_CHROMIUM, else `chromium` on PATH). WebGL2 renders headless only through software GL
// (SwiftShader), hence the ANGLE flags; the machine has no network beyond loopback, so every
// background connection Chromium would open on its own is switched off.
import { chromium } from 'playwright-core';

export const CHROMIUM_ARGS = [
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--disable-quic',
  '--no-first-run',
];

/** Starts headless chromium; `executablePath` defaults to SITETWIN_CHROMIUM or /usr/bin/chromium. */
export async function launchChromium(executablePath = process.env.SITETWIN_CHROMIUM || '/usr/bin/chromium') {
  // Root (CI) cannot use Chromium's sandbox; playwright passes --no-sandbox when this is off.
  return chromium.launch({ executablePath, headless: true, chromiumSandbox: false, args: CHROMIUM_ARGS });
}

/**
 * Waits until `window.sitetwin.ready` settles; returns `{firstFullViewMs, stats}` or throws with the
 * page's reason (its rejection, or that `window.sitetwin` never appeared).
 */
export async function waitReady(page, timeoutMs) {
  await page.waitForFunction(() => window.sitetwin && window.sitetwin.ready, null, { timeout: timeoutMs }).catch(() => {
    throw new Error(`window.sitetwin.ready did not appear within ${timeoutMs} ms (is app.js loaded?)`);
  });
  const outcome = await page.evaluate(
    (ms) =>
      Promise.race([
        window.sitetwin.ready.then(
          () => ({ ok: true }),
          (e) => ({ ok: false, why: `ready rejected: ${e && e.message ? e.message : e}` }),
        ),
        new Promise((resolve) => setTimeout(() => resolve({ ok: false, why: `ready did not resolve within ${ms} ms` }), ms)),
      ]),
    timeoutMs,
  );
  if (!outcome.ok) throw new Error(outcome.why);
  return page.evaluate(() => ({ firstFullViewMs: window.sitetwin.firstFullViewMs, stats: window.sitetwin.viewer.stats() }));
}
