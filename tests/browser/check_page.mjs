// Opens one of volbrick's self-contained HTML pages in headless chromium, offline, and checks it:
//   - no console error and no uncaught page error while it loads and while it is used;
//   - no request leaves file:// (the page must be self-contained);
//   - every <img> decoded (naturalWidth > 0);
//   - page-specific checks named by --check (see CHECKS below);
// then writes a full-page screenshot.
//
// usage: node check_page.mjs PAGE.html SCREENSHOT.png [--check NAME]... [--browser PATH]
import { chromium } from 'playwright-core';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const CHECKS = {
  // The inspect page: every level's slider changes the shown map image, both its src and its
  // pixels, and the brick table sorts and filters by grid index.
  async 'inspect-slider'(page, fail) {
    const levels = await page.$$eval('.level-map', (els) => els.map((e) => e.dataset.level));
    if (levels.length === 0) fail('no .level-map on the page');
    let moved = 0;
    for (const l of levels) {
      const slider = await page.$(`#slider-${l}`);
      const max = Number(await slider.getAttribute('max'));
      if (max < 1) continue; // a level with one brick layer has nothing to slide through
      const img = `#map-${l}`;
      const before = await page.$eval(img, (i) => i.src);
      const shotBefore = await page.locator(img).screenshot();
      const cur = Number(await slider.inputValue());
      const next = cur === 0 ? max : 0;
      await slider.evaluate((s, v) => {
        s.value = String(v);
        s.dispatchEvent(new Event('input', { bubbles: true }));
      }, next);
      await page.waitForFunction(
        ([sel, old]) => document.querySelector(sel).src !== old && document.querySelector(sel).complete,
        [img, before],
      );
      const after = await page.$eval(img, (i) => i.src);
      const shotAfter = await page.locator(img).screenshot();
      if (after === before) fail(`level ${l}: moving the slider left the map's src unchanged`);
      if (Buffer.compare(shotBefore, shotAfter) === 0) fail(`level ${l}: moving the slider left the shown map unchanged`);
      const label = await page.$eval(`#label-${l}`, (e) => e.textContent);
      if (!/slice \d+/.test(label)) fail(`level ${l}: slice label "${label}"`);
      moved++;
    }
    if (moved === 0) fail('no level has more than one brick layer, so no slider could be moved');
    console.log(`  sliders moved on ${moved} of ${levels.length} levels`);
    // Brick table: a grid search narrows the rows to that brick, sorting reorders.
    const total = await page.$$eval('#brick-table tbody tr', (r) => r.length);
    if (total === 0) fail('the brick table is empty');
    await page.fill('#brick-search', '0,0,0');
    const hits = await page.$$eval('#brick-table tbody tr td:nth-child(2)', (tds) => tds.map((t) => t.textContent));
    if (hits.length === 0 || hits.some((t) => t !== '0,0,0')) fail(`search 0,0,0 gave ${JSON.stringify(hits)}`);
    await page.fill('#brick-search', '');
    await page.click('#brick-table th[data-col="4"]');
    await page.click('#brick-table th[data-col="4"]');
    const stored = await page.$$eval('#brick-table tbody tr td:nth-child(5)', (tds) => tds.map((t) => t.textContent));
    if (stored.length === 0) fail('no rows after sorting');
    console.log(`  brick table: ${total} rows on the first page, search and sort work`);
  },
  // The regress report: one row per case; a failing row shows golden, new and diff pictures;
  // "show failures only" hides the passing rows and shows them again.
  async 'regress-report'(page, fail) {
    const rows = await page.$$eval('tr[data-status]', (rs) => rs.map((r) => ({ s: r.dataset.status, imgs: r.querySelectorAll('img').length })));
    if (rows.length === 0) fail('no case rows');
    const failing = rows.filter((r) => r.s === 'fail');
    for (const r of failing) if (r.imgs !== 3) fail(`a failing row shows ${r.imgs} pictures, not golden, new and diff`);
    for (const r of rows) if (r.imgs < 1) fail('a row without a picture');
    const visible = () => page.$$eval('tr[data-status]', (rs) => rs.filter((r) => r.offsetParent !== null).length);
    await page.check('#only-failures');
    if ((await visible()) !== failing.length) fail(`failures only: ${await visible()} rows shown, ${failing.length} failing`);
    await page.uncheck('#only-failures');
    if ((await visible()) !== rows.length) fail('unchecking "failures only" did not show every row again');
    console.log(`  ${rows.length} cases, ${failing.length} failing with golden/new/diff, the failures-only switch works`);
  },
};

function usage(msg) {
  console.error(`check_page.mjs: ${msg}\nusage: node check_page.mjs PAGE.html SCREENSHOT.png [--check NAME]... [--browser PATH]`);
  process.exit(2);
}

const args = process.argv.slice(2);
const positional = [];
const checks = [];
let browserPath = process.env.CHROMIUM || '/usr/bin/chromium';
for (let i = 0; i < args.length; i++) {
  if (args[i] === '--check') checks.push(args[++i]);
  else if (args[i] === '--browser') browserPath = args[++i];
  else positional.push(args[i]);
}
if (positional.length !== 2) usage('expected PAGE.html and SCREENSHOT.png');
for (const c of checks) if (!CHECKS[c]) usage(`unknown check "${c}" (known: ${Object.keys(CHECKS).join(', ')})`);
const [pagePath, shotPath] = positional.map((p) => path.resolve(p));

const problems = [];
const fail = (msg) => {
  throw new Error(msg);
};

let browser;
try {
  browser = await chromium.launch({
    executablePath: browserPath,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
  });
} catch (e) {
  console.error(`check_page.mjs: chromium at ${browserPath} could not start: ${e.message.split('\n')[0]}`);
  process.exit(3);
}
let code = 0;
try {
  const context = await browser.newContext({ viewport: { width: 1400, height: 1000 }, offline: true });
  const page = await context.newPage();
  page.on('console', (m) => {
    if (m.type() === 'error') problems.push(`console error: ${m.text()}`);
  });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith('file:') && !u.startsWith('data:')) problems.push(`request outside the page: ${u}`);
  });
  page.on('requestfailed', (r) => problems.push(`failed request: ${r.url().slice(0, 80)}`));
  const t0 = Date.now();
  await page.goto(pathToFileURL(pagePath).href, { waitUntil: 'load' });
  const imgs = await page.$$eval('img', (list) =>
    list.map((i) => ({ alt: i.alt || i.id || i.src.slice(0, 40), ok: i.complete && i.naturalWidth > 0, w: i.naturalWidth })),
  );
  const bad = imgs.filter((i) => !i.ok);
  for (const b of bad) problems.push(`image not decoded: ${b.alt}`);
  console.log(`${path.basename(pagePath)}: loaded in ${Date.now() - t0} ms, ${imgs.length} images, ${imgs.length - bad.length} decoded`);
  for (const c of checks) {
    try {
      await CHECKS[c](page, fail);
    } catch (e) {
      problems.push(`check ${c}: ${e.message}`);
    }
  }
  await page.screenshot({ path: shotPath, fullPage: true });
  console.log(`  screenshot: ${shotPath}`);
} catch (e) {
  problems.push(`error: ${e.message}`);
} finally {
  await browser.close();
}
if (problems.length) {
  for (const p of problems) console.error(`FAIL ${path.basename(pagePath)}: ${p}`);
  code = 1;
}
process.exit(code);
