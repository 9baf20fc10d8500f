// The phone viewer against a LIVE fathomd on the virtual rig: fathom-virtual-rig serves two
// GigE Vision cameras on loopback (320×256, 8 Hz, so it is cheap on a shared machine), fathomd
// tracks them, and Playwright drives Debian's chromium headless on a 360×740 phone viewport.
// Run by ctest as `node tests/browser/fathomd.test.mjs`; exits 77 when chromium is absent.
import { test, after, before } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readdirSync, readFileSync, rmSync } from 'node:fs';
import { join } from 'node:path';
import {
  env, requireParts, launchBrowser, startRig, writeDaemonConfig, startFathomd, controlToken,
  surveyCheck, stop, sleep, until, openPhonePage, onTimeout, threadStacks,
} from './harness.mjs';
import { fmt } from '../../ui_web/src/format.js';

requireParts({ live: true });

const PORT = Number(process.env.FATHOM_BROWSER_LIVE_PORT || 18082);
const BASE = `http://127.0.0.1:${PORT}/`;
const dir = join(env.artifacts, '..', 'browser_fathomd');
rmSync(dir, { recursive: true, force: true });
mkdirSync(dir, { recursive: true });
mkdirSync(env.artifacts, { recursive: true });
const surveysDir = join(dir, 'data', 'surveys');

let rig;
let daemon;
let config;
let token;
let browser;
const consoleErrors = [];
const tail = (name, n = 3000) => (existsSync(join(dir, name)) ? readFileSync(join(dir, name), 'utf8').slice(-n) : '');
const log = () => tail('fathomd.log');

// A wait that times out reports what the rig and the daemon were doing: their logs, the daemon's
// counters and, where gdb is installed, its threads' stacks.
onTimeout(() => [
  `--- fathomd.log (tail) ---\n${log()}`,
  `--- virtual-rig.log (tail) ---\n${tail('virtual-rig.log', 2000)}`,
  `--- stats.json ---\n${tail(join('data', 'stats.json'), 4000)}`,
  daemon?.exitCode === null ? `--- fathomd threads ---\n${threadStacks(daemon.pid)}` : '',
].join('\n'));

// deviceScaleFactor 1 except for the screenshots: WebGL is software-rendered here, and four times
// the pixels is CPU the daemon under test does not get.
function newPage({ viewport = { width: 360, height: 740 }, withToken = false, scale = 1 } = {}) {
  return openPhonePage(browser, withToken ? `${BASE}?token=${token}` : BASE, { viewport, scale, consoleErrors });
}

const surveys = () => (existsSync(surveysDir) ? readdirSync(surveysDir) : []);
const hudText = (page, f) => page.evaluate((f) => document.querySelector(`#hud [data-field="${f}"]`).textContent, f);

// Whatever fails, the rig and the daemon must not outlive the test (a leftover rig would answer
// on 127.0.0.1/127.0.0.2 for the next GigE Vision test).
const killChildren = () => {
  for (const c of [daemon, rig?.child]) if (c && c.exitCode === null) c.kill('SIGKILL');
};
process.on('exit', killChildren);

before(async () => {
  // 5 Hz: on a loaded 2-core machine a faster rig misses its GVCP answers.
  rig = await startRig({ dir, rateHz: 5 });
  config = writeDaemonConfig({ dir, calibration: rig.calibration, port: PORT, rateHz: 5 });
  daemon = await startFathomd({ dir, config, port: PORT });
  token = controlToken(dir);
  assert.match(token, /^[0-9a-f]{32}$/);
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  if (daemon) await stop(daemon);
  if (rig) await stop(rig.child);
});

test('the page loads from fathomd, connects and shows no console errors', async () => {
  const page = await newPage();
  await page.waitForSelector('#token-dialog:not([hidden])');  // first visit: the token prompt
  await page.click('#token-view');
  await until('the WebSocket', () => page.evaluate(() => document.body.dataset.link === 'open'));
  await until('a status', () => page.evaluate(() => Number(document.body.dataset.seq) > 0));
  assert.equal(await page.evaluate(() => document.body.dataset.role), 'view');
  const manifest = await page.evaluate(async () => {
    const res = await fetch('manifest.webmanifest');
    return { type: res.headers.get('content-type'), body: await res.json() };
  });
  assert.equal(manifest.type, 'application/manifest+json');
  assert.equal(manifest.body.display, 'standalone');
  // Home-screen icons: raster 192 and 512 px (what Chrome asks for), each served with its type.
  const sizes = manifest.body.icons.map((i) => i.sizes);
  assert.ok(sizes.includes('192x192') && sizes.includes('512x512'), JSON.stringify(sizes));
  const icons = await page.evaluate(async (list) => Promise.all(list.map(async (i) => {
    const res = await fetch(i.src);
    const bytes = new Uint8Array(await res.arrayBuffer());
    let size = 'any';
    if (i.type === 'image/png') {
      const img = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
      size = `${img.width}x${img.height}`;
    }
    return { status: res.status, type: res.headers.get('content-type'), wanted: i.type, size, sizes: i.sizes };
  })), manifest.body.icons);
  for (const i of icons) {
    assert.equal(i.status, 200);
    assert.equal(i.type, i.wanted);
    assert.equal(i.size, i.sizes);
  }
  const info = await page.evaluate(async () => (await fetch('/api/info')).json());
  assert.equal(info.protocol, 1);
  assert.ok(info.clients >= 1, JSON.stringify(info));
  assert.deepEqual(consoleErrors, []);
  await page.context().close();
});

test('HUD values update and agree with the status fathomd sends', async () => {
  const page = await newPage();
  await page.click('#token-view');
  // The rig is tracked: statuses carry a pose and a GSD.
  await until('a tracked status', () => [...page.statuses.values()].some((s) => Array.isArray(s.pose) && s.gsd_mm > 0), 600);
  const seen = new Set();
  // Until three different statuses have been compared (the rate is the rig's, not ours).
  for (let round = 0; round < 100 && seen.size < 3; round++) {
    const shown = await page.evaluate(() => {
      const el = (f) => document.querySelector(`#hud [data-field="${f}"]`);
      return {
        seq: Number(document.body.dataset.seq),
        gsd: el('gsd_mm').textContent, gsdCls: el('gsd_mm').dataset.cls,
        distance: el('distance_m').textContent, speed: el('speed').textContent,
        speedCls: el('speed').dataset.cls, exposure: el('exposure').textContent,
        state: el('state').textContent, confidence: el('confidence').textContent,
        pairs: el('pairs').textContent, storage: el('storage').textContent,
        temperature: el('temperature').textContent, fps: el('fps').textContent,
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
    assert.equal(shown.fps, fmt.fps(s.fps));
    seen.add(shown.seq);
    await sleep(300);
  }
  assert.ok(seen.size >= 3, `the HUD kept showing the same status (${[...seen]})`);
  // The daemon's own view agrees: what stats.json (written every 5 s) counts as tracked frames
  // is what the statuses said was being tracked.
  const last = [...page.statuses.values()].at(-1);
  // No survey yet: idle, or what tracking says about itself.
  assert.ok(['idle', 'lost', 'relocalising'].includes(last.state), `state ${last.state}`);
  assert.ok([...page.statuses.values()].some((s) => s.fps > 0), 'no status with fps > 0');
  assert.equal(last.exposure_mode, 'auto');
  assert.equal(last.capture_mode, 'timed');
  assert.deepEqual(last.target_gsd_mm, [5, 25]);
  const stats = await until('stats.json', () => {
    try {
      const j = JSON.parse(readFileSync(join(dir, 'data', 'stats.json'), 'utf8'));
      return j.frames_tracked > 0 ? j : null;
    } catch {
      return null;
    }
  }, 100);
  assert.ok(stats.frames_tracked > 0);
  // The live thumbnail arrived as a JPEG.
  await until('a thumbnail', () => page.evaluate(() => {
    const img = document.querySelector('#thumb');
    return img.complete && img.naturalWidth > 0;
  }));
  await page.context().close();
});

test('the map point count grows and the page holds the daemon\'s map', async () => {
  const page = await newPage();
  await page.click('#token-view');
  const first = await until('points', () => page.evaluate(() => window.fathom.pointCount), 600);
  const later = await until('more points', async () => {
    const n = await page.evaluate(() => window.fathom.pointCount);
    return n > first ? n : 0;
  }, 1500);  // new points come with keyframes: on a heavily loaded machine that took over 60 s once
  assert.ok(later > first);
  await until('in sync', () => page.evaluate(() => document.body.dataset.synced === 'yes'));
  // In sync means the page holds what the daemon's mirror holds (within what changed since).
  const [shown, info] = await page.evaluate(async () => [window.fathom.pointCount, await (await fetch('/api/info')).json()]);
  assert.ok(Math.abs(shown - info.points) <= Math.max(50, 0.2 * info.points), `page ${shown}, daemon ${info.points}`);
  assert.ok(await page.evaluate(() => window.fathom.view.keyframes.size) > 0);
  await page.context().close();
});

test('a page without the token cannot start a survey', async () => {
  const page = await newPage();
  await page.click('#token-view');
  await until('the WebSocket', () => page.evaluate(() => document.body.dataset.link === 'open'));
  await page.click('#btn-start');
  await page.waitForSelector('#token-dialog:not([hidden])');  // it asks for the token instead
  // A wrong token is refused and said so.
  await page.fill('#token-input', '0123456789abcdef0123456789abcdef');
  await page.click('#token-save');
  await until('the refusal', () => page.evaluate(() => /not valid/.test(document.querySelector('#toast').textContent)));
  assert.equal(await page.evaluate(() => document.body.dataset.role), 'view');
  const reply = await page.evaluate(() => window.fathom.conn.send('start'));
  assert.equal(reply.type, 'error');
  assert.equal(reply.code, 'unauthorized');
  await sleep(500);
  assert.deepEqual(surveys(), []);
  const state = [...page.statuses.values()].at(-1).state;
  assert.ok(!['surveying', 'paused'].includes(state), `state ${state}`);
  await page.context().close();
});

test('settings from the page reach the daemon: GSD range, overlap, capture and exposure mode', async () => {
  const page = await newPage({ withToken: true });
  await until('the control role', () => page.evaluate(() => document.body.dataset.role === 'control'));
  await until('a status', () => page.evaluate(() => window.fathom.status?.seq > 0));
  const latest = () => page.evaluate(() => window.fathom.status);
  await page.click('#btn-settings');
  await page.waitForSelector('#settings:not([hidden])');
  assert.equal(await page.inputValue('#gsd-min'), '5.0');  // filled from the status
  await page.fill('#gsd-min', '6');
  await page.fill('#gsd-max', '30');
  await page.click('#apply-gsd');
  await until('the new GSD range', async () => JSON.stringify((await latest()).target_gsd_mm) === '[6,30]', 900);
  await page.fill('#overlap', '70');
  await page.click('#apply-overlap');
  await until('the new overlap', async () => Math.abs((await latest()).overlap - 0.7) < 1e-6, 900);
  await page.selectOption('#capture-mode', 'smart');
  await until('smart capture', async () => (await latest()).capture_mode === 'smart', 900);
  await page.selectOption('#exposure-mode', 'manual');
  await page.fill('#exposure-us', '2500');
  await page.fill('#gain-db', '3');
  await page.click('#apply-exposure');
  await until('manual exposure on the frames', async () => {
    const s = await latest();
    return s.exposure_mode === 'manual' && Math.round(s.exposure_us) === 2500 && Math.abs(s.gain_db - 3) < 0.05;
  }, 600);
  // A value the device refuses comes back as one sentence, and nothing changes.
  await page.fill('#gsd-min', '40');
  await page.click('#apply-gsd');
  await until('the refusal', () => page.evaluate(() => document.querySelector('#toast').dataset.kind === 'error'));
  assert.match(await page.textContent('#toast'), /min_mm|max_mm/);
  assert.deepEqual((await latest()).target_gsd_mm, [6, 30]);
  // Back to what the other tests expect.
  await page.fill('#gsd-min', '5');
  await page.fill('#gsd-max', '25');
  await page.click('#apply-gsd');
  await page.selectOption('#capture-mode', 'timed');
  await page.selectOption('#exposure-mode', 'auto');
  await page.click('#apply-exposure');
  await until('defaults again', async () => {
    const s = await latest();
    return JSON.stringify(s.target_gsd_mm) === '[5,25]' && s.capture_mode === 'timed' && s.exposure_mode === 'auto';
  }, 900);
  await page.click('#settings-close');
  await page.context().close();
});

test('start and stop from the page create a survey folder with saved pairs', async () => {
  const page = await newPage({ withToken: true });
  await until('the control role', () => page.evaluate(() => document.body.dataset.role === 'control'));
  assert.equal(await page.evaluate(() => location.search), '');  // the token left the address bar
  await until('tracking', () => page.evaluate(() => Array.isArray(window.fathom.status?.pose)), 600);
  await page.click('#btn-start');
  // The reply comes back as a toast; the status then names the open survey (its state may say
  // lost or camera_disconnected instead of surveying while the loaded machine starves the rig).
  await until('the reply to start', () => page.evaluate(() => !document.querySelector('#toast').hidden));
  const toast = await page.evaluate(() => ({ kind: document.querySelector('#toast').dataset.kind, text: document.querySelector('#toast').textContent }));
  assert.equal(toast.kind, 'ok', toast.text);
  await until('the survey in the status', () => page.evaluate(() => window.fathom.status?.survey), 900);
  assert.equal(await page.textContent('#btn-start'), 'Stop');
  const name = await page.evaluate(() => window.fathom.status.survey);
  assert.match(name, /^[A-Za-z0-9._-]+$/);
  await until('three saved pairs', () => page.evaluate(() => window.fathom.status.pairs_saved >= 3), 900);
  await until('saved-pair frusta', () => page.evaluate(() => window.fathom.view.saved.size >= 2));
  assert.match(await hudText(page, 'pairs'), /^\d+ saved/);
  await page.screenshot({ path: join(env.artifacts, 'fathomd-360x740-surveying.png') });
  await page.click('#btn-start');  // now labelled Stop
  await until('stopped', () => page.evaluate(() => !window.fathom.status?.survey), 600);
  assert.deepEqual(surveys(), [name]);
  const folder = join(surveysDir, name);
  await until('the survey closed', () => {
    try {
      return JSON.parse(readFileSync(join(folder, 'survey.json'), 'utf8')).closed === true;
    } catch {
      return false;
    }
  });
  const rows = readFileSync(join(folder, 'images.csv'), 'utf8').split('\n').filter((l) => l && !l.startsWith('#'));
  assert.ok(rows.length >= 1 + 3, `images.csv has ${rows.length} lines`);
  const check = surveyCheck(folder);
  assert.equal(check.code, 0, check.output);
  // The survey is listed and downloads.
  const listed = await page.evaluate(async () => (await (await fetch('/api/surveys', { headers: { Authorization: `Bearer ${window.fathom.conn.token}` } })).json()).surveys);
  assert.equal(listed[0].name, name);
  const tarBytes = await page.evaluate(async (url) => (await (await fetch(`${url}?token=${window.fathom.conn.token}`)).arrayBuffer()).byteLength, listed[0].download);
  assert.ok(tarBytes > 1024 && tarBytes % 512 === 0, `tar of ${tarBytes} bytes`);
  await page.context().close();
});

test('screenshots and layout: portrait, landscape and dive mode', async () => {
  const page = await newPage({ withToken: true, scale: 2 });
  await until('points', () => page.evaluate(() => window.fathom.pointCount > 50), 600);
  await until('a thumbnail', () => page.evaluate(() => document.querySelector('#thumb').naturalWidth > 0));
  await sleep(500);
  await page.screenshot({ path: join(env.artifacts, 'fathomd-360x740.png') });
  // Everything a surveyor needs is on screen, in both orientations, without scrolling.
  const onScreen = () => page.evaluate(() => {
    const ids = ['btn-start', 'btn-pause', 'btn-mark', 'btn-dive', 'btn-settings', 'tile-gsd', 'tile-distance', 'tile-speed', 'map'];
    const bad = [];
    for (const id of ids) {
      const r = document.getElementById(id).getBoundingClientRect();
      if (r.width < 20 || r.height < 20 || r.left < -1 || r.top < -1 || r.right > innerWidth + 1 || r.bottom > innerHeight + 1) bad.push(`${id} ${JSON.stringify(r)}`);
    }
    // Every HUD field with something to say is inside the HUD's box (not scrolled or cut off).
    const hud = document.getElementById('hud').getBoundingClientRect();
    for (const el of document.querySelectorAll('#hud [data-field]')) {
      if (!el.textContent || el.dataset.field === 'speed_bar') continue;
      const r = el.getBoundingClientRect();
      if (r.top < hud.top - 1 || r.bottom > hud.bottom + 1 || r.left < hud.left - 1 || r.right > hud.right + 1) bad.push(`${el.dataset.field} outside the HUD`);
    }
    const overflow = document.documentElement.scrollWidth - innerWidth;
    if (overflow > 0) bad.push(`page ${overflow}px wider than the screen`);
    return bad;
  });
  assert.deepEqual(await onScreen(), []);
  await page.setViewportSize({ width: 740, height: 360 });
  await sleep(500);
  assert.deepEqual(await onScreen(), []);
  await page.screenshot({ path: join(env.artifacts, 'fathomd-740x360-landscape.png') });
  await page.setViewportSize({ width: 360, height: 740 });
  await page.click('#btn-dive');
  await sleep(500);
  // Dive mode: the GSD in large type, the same value as the HUD.
  const dive = await page.evaluate(() => {
    const g = document.querySelector('#dive [data-field="gsd_mm"]');
    return { px: parseFloat(getComputedStyle(g).fontSize), text: g.textContent, hud: document.querySelector('#hud [data-field="gsd_mm"]').textContent };
  });
  assert.ok(dive.px >= 60, `dive GSD is ${dive.px}px`);
  assert.equal(dive.text, dive.hud);
  await page.screenshot({ path: join(env.artifacts, 'fathomd-360x740-dive.png') });
  await page.click('#btn-dive');
  // Free orbit: a drag on the map leaves follow mode; the button brings it back.
  assert.equal(await page.evaluate(() => window.fathom.view.follow), true);
  const box = await page.locator('#map').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 80, box.y + box.height / 2 + 20, { steps: 5 });
  await page.mouse.up();
  assert.equal(await page.evaluate(() => window.fathom.view.follow), false);
  assert.equal(await page.getAttribute('#btn-follow', 'data-on'), 'no');
  await page.click('#btn-follow');
  assert.equal(await page.evaluate(() => window.fathom.view.follow), true);
  // Colouring by multiplicity recolours the cloud (the in-range green is gone).
  await page.click('#btn-settings');
  await page.selectOption('#colour-mode', 'multiplicity');
  await page.click('#settings-close');
  const colours = await page.evaluate(() => {
    const v = window.fathom.view;
    const c = v.pointsGeometry.attributes.color.array;
    let green = 0;
    for (let i = 0; i < v.count; i++) if (c[3 * i] < 0.2 && c[3 * i + 1] > 0.8 && c[3 * i + 2] < 0.4) green++;
    return { mode: v.colourMode, green, count: v.count };
  });
  assert.equal(colours.mode, 'multiplicity');
  assert.ok(colours.green < colours.count / 2, JSON.stringify(colours));
  await page.context().close();
  assert.ok(existsSync(join(env.artifacts, 'fathomd-360x740.png')));
});

test('killing and restarting fathomd: the page reconnects and resyncs', async () => {
  const page = await newPage({ withToken: true });
  await until('in sync', () => page.evaluate(() => document.body.dataset.synced === 'yes' && window.fathom.pointCount > 0), 600);
  const before = await page.evaluate(() => ({ resets: window.fathom.sync.resets, seq: window.fathom.status.seq, count: window.fathom.pointCount }));
  await stop(daemon, 'SIGKILL');
  await until('reconnecting', () => page.evaluate(() => document.body.dataset.link === 'reconnecting'));
  // fathomd exits 1 when it finds no camera at start; like systemd's Restart=on-failure, try
  // again (the rig may still be answering the killed daemon's last requests).
  for (let attempt = 1; ; attempt++) {
    try {
      daemon = await startFathomd({ dir, config, port: PORT });
      break;
    } catch (e) {
      if (attempt === 3) throw e;
      await sleep(2000);
    }
  }
  await until('reconnected', () => page.evaluate(() => document.body.dataset.link === 'open'));
  // A snapshot (reset flag) first, then diffs until in sync.
  await until('resynced', () => page.evaluate((b) => window.fathom.sync.resets > b.resets && document.body.dataset.synced === 'yes', before), 600);
  // The new daemon's status sequence started again, and the page took it.
  await until('fresh statuses', () => page.evaluate((b) => window.fathom.status.seq < b.seq, before));
  // The new daemon tracks again and its map reaches the page.
  await until('tracking again', () => page.evaluate(() => Array.isArray(window.fathom.status?.pose)), 900);
  await until('new points', () => page.evaluate(() => window.fathom.pointCount > 0), 600);
  const [shown, info] = await page.evaluate(async () => [window.fathom.pointCount, await (await fetch('/api/info')).json()]);
  // The cloud is the new daemon's, not the old one's plus the new one's.
  assert.ok(shown <= info.points + 50, `page shows ${shown} points, the daemon has ${info.points}`);
  assert.equal(await page.evaluate(() => document.body.dataset.role), 'control');  // token re-sent
  await page.context().close();
  assert.deepEqual(consoleErrors, [], log());
});
