// Browser tests of the phone viewer: Playwright drives Debian's chromium headless on a 360×740
// phone viewport against fathom-web-standin (the web server fed by a synthetic rig).
// Run by ctest as `node tests/browser/viewer.test.mjs`; exits 77 when chromium is absent.
import { test, after, before } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import {
  env, requireParts, launchBrowser, startStandin, stop, tempDir, sleep, until, openPhonePage,
} from './harness.mjs';
import { fmt } from '../../ui_web/src/format.js';

requireParts();

const PORT = Number(process.env.FATHOM_BROWSER_PORT || 18080);
const TOKEN = 'browsertest0123456789abcdef';
const BASE = `http://127.0.0.1:${PORT}/`;
const surveysDir = tempDir('fathom-browser-surveys');
mkdirSync(env.artifacts, { recursive: true });

let standin;
let browser;
const consoleErrors = [];

function newPage({ viewport = { width: 360, height: 740 }, token = null } = {}) {
  return openPhonePage(browser, token ? `${BASE}?token=${token}` : BASE, { viewport, scale: 2, consoleErrors });
}

const surveys = () => readdirSync(surveysDir).filter((n) => n.startsWith('survey-'));

before(async () => {
  standin = await startStandin({ port: PORT, token: TOKEN, surveysDir });
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  if (standin) await stop(standin);
});

test('the page loads, connects and shows no console errors', async () => {
  const page = await newPage();
  // First visit: the token prompt; this phone chooses to view only.
  await page.waitForSelector('#token-dialog:not([hidden])');
  await page.click('#token-view');
  await until('the WebSocket', () => page.evaluate(() => document.body.dataset.link === 'open'));
  await until('a status', () => page.evaluate(() => Number(document.body.dataset.seq) > 0));
  assert.equal(await page.evaluate(() => document.body.dataset.role), 'view');
  const manifest = await page.evaluate(async () => (await fetch('manifest.webmanifest')).headers.get('content-type'));
  assert.equal(manifest, 'application/manifest+json');
  assert.deepEqual(consoleErrors, []);
  await page.context().close();
});

test('HUD values update and agree with the status sent', async () => {
  const page = await newPage();
  await page.click('#token-view');
  await until('statuses', () => page.statuses.size >= 3);
  const seen = new Set();
  for (let round = 0; round < 5; round++) {
    const shown = await page.evaluate(() => {
      const text = (f) => document.querySelector(`#hud [data-field="${f}"]`).textContent;
      return {
        seq: Number(document.body.dataset.seq),
        gsd: text('gsd_mm'),
        gsdCls: document.querySelector('#hud [data-field="gsd_mm"]').dataset.cls,
        distance: text('distance_m'),
        speed: text('speed'),
        speedCls: document.querySelector('#hud [data-field="speed"]').dataset.cls,
        exposure: text('exposure'),
        state: text('state'),
        confidence: text('confidence'),
        pairs: text('pairs'),
        storage: text('storage'),
        temperature: text('temperature'),
      };
    });
    const s = await until(`status ${shown.seq} on the wire`, () => page.statuses.get(shown.seq));
    assert.equal(shown.gsd, fmt.gsd(s.gsd_mm));
    assert.equal(shown.gsdCls, s.gsd_class);
    assert.equal(shown.distance, fmt.distance(s.distance_m));
    assert.equal(shown.speed, fmt.speed(s.speed_mps, s.v_max_mps));
    assert.equal(shown.speedCls, s.speed_class);
    assert.equal(shown.exposure, fmt.exposure(s.exposure_us, s.gain_db));
    assert.equal(shown.state, fmt.state(s.state));
    assert.equal(shown.confidence, fmt.confidence(s.confidence));
    assert.equal(shown.pairs, fmt.pairs(s.pairs_saved, s.targets_left, s.pairs_durable, s.saving_stopped));
    assert.equal(shown.storage, fmt.storage(s.storage_free_bytes, s.storage_left_s));
    assert.equal(shown.temperature, fmt.temperature(s.temperature_c, s.throttled));
    seen.add(shown.seq);
    await sleep(300);
  }
  assert.ok(seen.size >= 3, `the HUD kept showing the same status (${[...seen]})`);
  // The live thumbnail arrived as a JPEG.
  await until('a thumbnail', () => page.evaluate(() => {
    const img = document.querySelector('#thumb');
    return img.complete && img.naturalWidth > 0;
  }));
  await page.context().close();
});

test('the point count grows', async () => {
  const page = await newPage();
  await page.click('#token-view');
  const first = await until('points', () => page.evaluate(() => window.fathom.pointCount));
  const later = await until('more points', async () => {
    const n = await page.evaluate(() => window.fathom.pointCount);
    return n > first + 100 ? n : 0;
  });
  assert.ok(later > first);
  assert.equal(await page.evaluate(() => document.body.dataset.synced), 'yes');
  await page.context().close();
});

test('a page without the token cannot start a survey', async () => {
  const page = await newPage();
  await page.click('#token-view');
  await until('the WebSocket', () => page.evaluate(() => document.body.dataset.link === 'open'));
  await page.click('#btn-start');
  await page.waitForSelector('#token-dialog:not([hidden])');  // it asks for the token instead
  await page.click('#token-view');
  const reply = await page.evaluate(() => window.fathom.conn.send('start'));
  assert.equal(reply.type, 'error');
  assert.equal(reply.code, 'unauthorized');
  await sleep(500);
  assert.deepEqual(surveys(), []);
  assert.notEqual(await page.evaluate(() => window.fathom.status.state), 'surveying');
  await page.context().close();
});

test('start and stop from the page with the token create a survey', async () => {
  const page = await newPage({ token: TOKEN });
  await until('the control role', () => page.evaluate(() => document.body.dataset.role === 'control'));
  assert.equal(await page.evaluate(() => location.search), '');  // the token left the address bar
  await page.click('#btn-start');
  await until('surveying', () => page.evaluate(() => window.fathom.status?.state === 'surveying'));
  await until('two saved pairs', () => page.evaluate(() => window.fathom.status.pairs_saved >= 2));
  await until('saved-pair frusta', () => page.evaluate(() => window.fathom.view.saved.size >= 2));
  await page.screenshot({ path: join(env.artifacts, 'viewer-360x740-surveying.png') });
  await page.click('#btn-start');  // now labelled Stop
  await until('stopped', () => page.evaluate(() => window.fathom.status?.state === 'stopped'));
  const names = surveys();
  assert.equal(names.length, 1);
  const meta = JSON.parse(readFileSync(join(surveysDir, names[0], 'survey.json'), 'utf8'));
  assert.equal(meta.state, 'closed');
  assert.ok(meta.pairs >= 2);
  assert.ok(readdirSync(join(surveysDir, names[0], 'images')).length >= 4);
  // The survey is listed and downloads as a tar.
  const listed = await page.evaluate(async () => (await (await fetch('/api/surveys', { headers: { Authorization: `Bearer ${window.fathom.conn.token}` } })).json()).surveys);
  assert.equal(listed[0].name, names[0]);
  const tarBytes = await page.evaluate(async (url) => (await (await fetch(`${url}?token=${window.fathom.conn.token}`)).arrayBuffer()).byteLength, listed[0].download);
  assert.ok(tarBytes > 1024 && tarBytes % 512 === 0);
  await page.context().close();
});

test('screenshots: portrait, landscape and dive mode', async () => {
  const page = await newPage({ token: TOKEN });
  await until('points', () => page.evaluate(() => window.fathom.pointCount > 200));
  await until('a thumbnail', () => page.evaluate(() => document.querySelector('#thumb').naturalWidth > 0));
  await page.screenshot({ path: join(env.artifacts, 'viewer-360x740.png') });
  await page.setViewportSize({ width: 740, height: 360 });
  await sleep(300);
  await page.screenshot({ path: join(env.artifacts, 'viewer-740x360-landscape.png') });
  await page.setViewportSize({ width: 360, height: 740 });
  await page.click('#btn-dive');
  await sleep(300);
  await page.screenshot({ path: join(env.artifacts, 'viewer-360x740-dive.png') });
  // The HUD fits a 360-px-wide screen without horizontal scrolling.
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.ok(overflow <= 0, `page is ${overflow}px wider than the screen`);
  await page.click('#btn-dive');
  await page.context().close();
  assert.ok(existsSync(join(env.artifacts, 'viewer-360x740.png')));
});

test('killing and restarting the server: the page reconnects and resyncs', async () => {
  const page = await newPage({ token: TOKEN });
  await until('in sync', () => page.evaluate(() => document.body.dataset.synced === 'yes' && window.fathom.pointCount > 0));
  const before = await page.evaluate(() => ({ resets: window.fathom.sync.resets, seq: window.fathom.status.seq, count: window.fathom.pointCount }));
  await stop(standin, 'SIGKILL');
  await until('reconnecting', () => page.evaluate(() => document.body.dataset.link === 'reconnecting'));
  standin = await startStandin({ port: PORT, token: TOKEN, surveysDir });
  await until('reconnected', () => page.evaluate(() => document.body.dataset.link === 'open'));
  await until('resynced', () => page.evaluate((b) => window.fathom.sync.resets > b.resets && document.body.dataset.synced === 'yes', before));
  // The new server's status sequence started again, and the page took it.
  await until('fresh statuses', () => page.evaluate((b) => window.fathom.status.seq < b.seq, before));
  // The cloud is the new server's, not the old one's plus the new one's.
  const shown = await page.evaluate(() => window.fathom.pointCount);
  const info = await page.evaluate(async () => (await (await fetch('/api/info')).json()));
  assert.ok(shown <= info.points + 5, `page shows ${shown} points, the server has ${info.points}`);
  assert.ok(shown < before.count + info.points);
  assert.equal(await page.evaluate(() => document.body.dataset.role), 'control');  // token re-sent
  await page.context().close();
  assert.deepEqual(consoleErrors, []);
});
