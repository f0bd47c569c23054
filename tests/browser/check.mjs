// Opens a roadtest report in headless Chromium (the system's: ROADTEST_CHROMIUM or
// /usr/bin/chromium, driven by playwright-core, which downloads no browser) and checks
// what a reader would: no console errors, every sortable table sorts both ways by a
// numeric column, every video loads and plays (every inline animation decodes), and a
// screenshot of the page's top. Prints one JSON object; exits 1 if a check failed.
//
//   node tests/browser/check.mjs REPORT.html SCREENSHOT.png
import { chromium } from 'playwright-core';
import { pathToFileURL } from 'node:url';
import path from 'node:path';

const [report, shot] = process.argv.slice(2);
if (!report || !shot) {
  console.error('usage: node check.mjs REPORT.html SCREENSHOT.png');
  process.exit(2);
}
const browser = await chromium.launch({
  executablePath: process.env.ROADTEST_CHROMIUM || '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--autoplay-policy=no-user-gesture-required', '--hide-scrollbars'],
});
const out = { console_errors: [], requests_outside: [], tables: [], videos: [], images: [] };
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1 });
  page.on('console', (m) => { if (m.type() === 'error') out.console_errors.push(m.text()); });
  page.on('pageerror', (e) => out.console_errors.push(String(e)));
  // A self-contained page asks for nothing but itself and its data: URIs.
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith('data:') && u !== pathToFileURL(path.resolve(report)).href) out.requests_outside.push(u);
  });
  await page.goto(pathToFileURL(path.resolve(report)).href, { waitUntil: 'load' });
  // The page as it opens, before any click: what the committed screenshot shows.
  await page.screenshot({ path: shot });

  // Sorting: in each table, the first column whose cells are all numbers and not all
  // equal; a click sorts it ascending, a second descending.
  const ids = await page.$$eval('table.sortable', (ts) => ts.map((t) => t.id));
  for (const id of ids) {
    const col = await page.$eval(`#${id}`, (t) => {
      const n = t.tHead.rows[0].cells.length;
      for (let c = 0; c < n; c++) {
        const v = Array.from(t.tBodies[0].rows).map((r) => parseFloat(r.cells[c].textContent));
        if (v.length > 1 && v.every((x) => !isNaN(x)) && new Set(v).size > 1) return c;
      }
      return -1;
    });
    if (col < 0) continue;
    const values = () => page.$eval(`#${id}`, (t, c) =>
      Array.from(t.tBodies[0].rows).map((r) => parseFloat(r.cells[c].textContent)), col);
    const head = page.locator(`#${id} thead th`).nth(col);
    await head.scrollIntoViewIfNeeded();
    await head.click();
    const up = await values();
    await head.click();
    const down = await values();
    const sorted = (v, s) => v.every((x, i) => i === 0 || s * (x - v[i - 1]) >= 0);
    out.tables.push({ id, column: col, rows: up.length, ascending: sorted(up, 1), descending: sorted(down, -1) });
  }

  // Videos: loaded, then playing (the clock moves).
  const videos = await page.$$('video');
  for (const [i, v] of videos.entries()) {
    const r = await v.evaluate(async (el) => {
      if (el.readyState < 2) {
        await new Promise((ok, fail) => {
          el.addEventListener('loadeddata', ok, { once: true });
          el.addEventListener('error', () => fail(new Error('video error ' + (el.error && el.error.code))), { once: true });
          setTimeout(() => fail(new Error('no data in 10 s')), 10000);
        });
      }
      el.muted = true;
      await el.play();
      const t0 = el.currentTime;
      await new Promise((ok) => setTimeout(ok, 700));
      const played = { width: el.videoWidth, height: el.videoHeight, duration_s: el.duration, advanced_s: el.currentTime - t0, paused: el.paused };
      el.pause();
      el.currentTime = 0;
      return played;
    }).catch((e) => ({ error: String(e) }));
    out.videos.push({ index: i, ...r });
  }
  out.images = await page.$$eval('img', (imgs) => imgs.map((im) => ({ complete: im.complete, width: im.naturalWidth })));
} finally {
  await browser.close();
}
const failed =
  out.console_errors.length > 0 ||
  out.requests_outside.length > 0 ||
  out.tables.some((t) => !t.ascending || !t.descending) ||
  out.videos.some((v) => v.error || !(v.advanced_s > 0) || v.paused) ||
  out.images.some((im) => !im.complete || im.width === 0);
out.passed = !failed;
console.log(JSON.stringify(out));
process.exit(failed ? 1 : 0);
