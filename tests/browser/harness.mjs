// Shared by the browser tests and the measurement scripts: starts fathom-web-standin, or
// fathom-virtual-rig + fathomd, and Debian's chromium (through playwright-core from
// ui_web/node_modules).
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import { existsSync, mkdtempSync, openSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
export const root = join(here, '..', '..');
const require = createRequire(join(root, 'ui_web', 'package.json'));

export const env = {
  standin: process.env.FATHOM_STANDIN || join(root, 'build', 'bin', 'fathom-web-standin'),
  uiDir: process.env.FATHOM_UI_DIR || join(root, 'build', 'ui_web'),
  artifacts: process.env.FATHOM_ARTIFACTS || join(root, 'build', 'tests', 'artifacts'),
  chromium: process.env.FATHOM_CHROMIUM || '/usr/bin/chromium',
  bin: process.env.FATHOM_BIN || join(root, 'build', 'bin'),
};

// Exits 77 (ctest: skipped) when a part the test needs is absent here. `live`: the daemon and
// the virtual rig instead of the stand-in (those are built by the same tree, so their absence
// is a build problem, reported as a failure, not a skip).
export function requireParts({ live = false } = {}) {
  if (live) {
    for (const name of ['fathomd', 'fathom', 'fathom-virtual-rig']) {
      if (!existsSync(join(env.bin, name))) {
        console.error(`error: ${join(env.bin, name)} is missing (build it first)`);
        process.exit(1);
      }
    }
  }
  const parts = [['chromium', env.chromium], ['the built viewer', join(env.uiDir, 'index.html')]];
  if (!live) parts.push(['the stand-in', env.standin]);
  for (const [what, path] of parts) {
    if (!existsSync(path)) {
      console.log(`skipped: ${what} (${path}) is missing`);
      process.exit(77);
    }
  }
}

export function loadPlaywright() {
  return require('playwright-core');
}

// `nice`: run chromium at the lowest CPU priority (measurements: real phones render on their
// own CPUs, so here their software WebGL must not take the cores from the daemon under test).
export async function launchBrowser({ nice = false } = {}) {
  const { chromium } = loadPlaywright();
  let executablePath = env.chromium;
  if (nice) {
    executablePath = join(tempDir('fathom-nice-chromium'), 'chromium');
    writeFileSync(executablePath, `#!/bin/sh\nexec nice -n 19 ${env.chromium} "$@"\n`, { mode: 0o755 });
  }
  return chromium.launch({
    executablePath,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic',
      '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
}

// Starts the stand-in and resolves once it prints its URL.
export function startStandin({ port, token, surveysDir, extra = [] }) {
  return new Promise((resolve, reject) => {
    const args = ['--port', String(port), '--bind', '127.0.0.1', '--static-dir', env.uiDir,
      '--surveys-dir', surveysDir, '--token', token, ...extra];
    const child = spawn(env.standin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    const timer = setTimeout(() => reject(new Error(`stand-in did not start: ${out}`)), 30000);
    child.stdout.on('data', (d) => {
      out += d;
      if (out.includes('http://')) {
        clearTimeout(timer);
        resolve(child);
      }
    });
    child.stderr.on('data', (d) => (out += d));
    child.on('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`stand-in exited (${code}): ${out}`));
    });
  });
}

export function stop(child, signal = 'SIGTERM') {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve();
    child.removeAllListeners('exit');
    child.on('exit', () => resolve());
    child.kill(signal);
  });
}

export function tempDir(name) {
  return mkdtempSync(join(tmpdir(), `${name}-`));
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// What a timed-out wait adds to its error (a test sets it to the tails of its daemons' logs), so
// a failure in CI says what the processes under test were doing.
let diagnose = () => '';
export function onTimeout(fn) {
  diagnose = fn;
}

// Polls fn() until it returns a truthy value (each poll is a page round trip, not a timing
// assertion); throws with `what` after `tries`, and with what onTimeout's function reports.
export async function until(what, fn, tries = 300, everyMs = 100) {
  for (let i = 0; i < tries; i++) {
    const v = await fn();
    if (v) return v;
    await sleep(everyMs);
  }
  let report = '';
  try {
    report = diagnose();
  } catch (e) {
    report = `(diagnostics failed: ${e.message})`;
  }
  throw new Error(`timed out waiting for ${what}${report ? `\n${report}` : ''}`);
}

// The threads' stacks of a live process, when gdb is installed ('' otherwise): what a stuck
// daemon is waiting on.
export function threadStacks(pid) {
  const r = spawnSync('gdb', ['-p', String(pid), '-batch', '-nx', '-ex', 'thread apply all bt 12'],
    { encoding: 'utf8', timeout: 60000 });
  if (r.error) return '';
  return (r.stdout || '').split('\n').filter((l) => /^(Thread|#)/.test(l)).join('\n');
}

// The virtual rig: two GigE Vision cameras on 127.0.0.1/127.0.0.2 rendering `scene`; resolves
// once it has written its calibration (it serves from then on). Needs 127.0.0.2 on lo; exits
// the process with 77 when the rig says it cannot bind it (not root, address absent).
export async function startRig({ dir, scene = 'facade', width = 320, height = 256, rateHz = 8 }) {
  const calibration = join(dir, 'rig.yaml');
  const log = join(dir, 'virtual-rig.log');
  const child = spawn(join(env.bin, 'fathom-virtual-rig'), ['--scene', scene, '--time', 'realtime',
    '--rate', String(rateHz), '--width', String(width), '--height', String(height),
    '--calibration-out', calibration], { stdio: ['ignore', openSync(log, 'w'), openSync(log, 'a')] });
  for (let i = 0; i < 200 && !existsSync(calibration); i++) {
    if (child.exitCode !== null) break;
    await sleep(100);
  }
  if (!existsSync(calibration)) {
    const text = readFileSync(log, 'utf8');
    child.kill('SIGKILL');
    if (/root|127\.0\.0\.2/.test(text)) {
      console.log(`skipped: the virtual rig cannot serve here: ${text}`);
      process.exit(77);
    }
    throw new Error(`the virtual rig did not start: ${text}`);
  }
  return { child, calibration };
}

// A fathom.yaml for fathomd on the virtual rig.
// The default GSD range holds the facade scene at 320×256 (GSD ≈ 10–15 mm), so points are green.
export function writeDaemonConfig({ dir, calibration, port, width = 320, height = 256, rateHz = 8,
  captureMode = 'timed', timedRateHz = 2, gsdMm = [5, 25] }) {
  const path = join(dir, 'fathom.yaml');
  writeFileSync(path, [
    'device:', '  name: browser-test', `  data_dir: ${join(dir, 'data')}`,
    'cameras:', '  backend: aravis', '  left: {id: FATHOM-VR0}', '  right: {id: FATHOM-VR1}',
    '  pixel_format: BayerRG8', `  width: ${width}`, `  height: ${height}`, `  rate_hz: ${rateHz}`,
    '  exposure_us: 3000', `  calibration: ${calibration}`,
    'tracking:', '  features: 500',
    'survey:', `  gsd_min_mm: ${gsdMm[0]}`, `  gsd_max_mm: ${gsdMm[1]}`, `  capture_mode: ${captureMode}`,
    `  timed_rate_hz: ${timedRateHz}`,
    'web:', `  port: ${port}`, '  bind: 127.0.0.1', '',
  ].join('\n'));
  return path;
}

// Starts fathomd and resolves once its web server answers /api/info. The log goes to
// dir/fathomd.log (appended, so a restart keeps the first run's lines).
export async function startFathomd({ dir, config, port }) {
  const log = join(dir, 'fathomd.log');
  const child = spawn(join(env.bin, 'fathomd'), ['--config', config, '--ui', env.uiDir],
    { stdio: ['ignore', openSync(log, 'a'), openSync(log, 'a')] });
  for (let i = 0; i < 300; i++) {
    if (child.exitCode !== null) {
      throw new Error(`fathomd exited (${child.exitCode}): ${readFileSync(log, 'utf8')}`);
    }
    try {
      const res = await fetch(`http://127.0.0.1:${port}/api/info`);
      if (res.ok) return child;
    } catch {
      // not listening yet
    }
    await sleep(100);
  }
  child.kill('SIGKILL');
  throw new Error(`fathomd did not answer on ${port}: ${readFileSync(log, 'utf8')}`);
}

export const controlToken = (dir) => readFileSync(join(dir, 'data', 'control_token'), 'utf8').trim();

// `fathom survey check DIR`: {code, output}.
export function surveyCheck(folder) {
  const r = spawnSync(join(env.bin, 'fathom'), ['survey', 'check', folder], { encoding: 'utf8' });
  return { code: r.status, output: `${r.stdout}${r.stderr}` };
}

// A phone page on `url`: touch, mobile, `viewport`, device scale `scale`. Console errors and page
// errors go to `consoleErrors` (a refused connection while the server is down is expected in
// the restart tests); `page.statuses` collects every status the page receives, by seq, straight
// off the WebSocket.
export async function openPhonePage(browser, url, { viewport, scale, consoleErrors }) {
  const context = await browser.newContext({ viewport, hasTouch: true, isMobile: true, deviceScaleFactor: scale });
  const page = await context.newPage();
  page.on('console', (m) => {
    if (m.type() === 'error' && !/ERR_CONNECTION_REFUSED|WebSocket connection/.test(m.text())) {
      consoleErrors.push(m.text());
    }
  });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  page.statuses = new Map();
  page.on('websocket', (ws) => {
    ws.on('framereceived', (f) => {
      if (typeof f.payload !== 'string') return;
      const m = JSON.parse(f.payload);
      if (m.type === 'status') page.statuses.set(m.seq, m);
    });
  });
  await page.goto(url);
  return page;
}
