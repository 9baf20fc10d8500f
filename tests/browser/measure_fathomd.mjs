// Figures for the issue note, measured on a live fathomd on the virtual rig with headless
// chromium phones (not a test; never in `make test`):
//  - trigger-to-status latency at the browser, p50/p95: the phone's receipt time minus the
//    status's t_trigger_ms (the rig, fathomd and chromium share this machine's clock), and
//    publish-to-receipt (t_pub_ms) beside it;
//  - average link use per phone during a survey (WebSocket payload bytes received / s);
//  - pairs/s with N phones connected vs none: tracked frames/s and saved pairs/s from fathomd's
//    stats.json, over the same window, in the same survey mode.
// Usage (from the repository root, after building fathomd, fathom, fathom-virtual-rig and the
// viewer into build/):
//   node tests/browser/measure_fathomd.mjs [--bin build/bin] [--ui build/ui_web] [--seconds 30]
//        [--phones 2] [--width 320] [--height 256] [--rate 10] [--capture overlap|new_points|timed]
//        [--port 18092] [--rounds 3] [--no-nice]
// or `cmake --build build --target fathom_measure_web`. The phones' chromium runs at nice 19
// (--no-nice to turn that off): on a real survey each phone renders on its own CPU, so what the
// figures should show is what serving them costs the daemon, not this machine's software WebGL. Prints JSON and writes it to
// build/tests/artifacts/fathomd_web_measure.json. The GigE Vision rig needs 127.0.0.2 on lo and
// must not run beside another rig (UDP 3956).
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { cpus, loadavg } from 'node:os';

const arg = (name, d) => {
  const i = process.argv.indexOf(`--${name}`);
  return i >= 0 ? process.argv[i + 1] : d;
};
// Paths are taken before the harness reads its environment.
if (arg('bin')) process.env.FATHOM_BIN = resolve(arg('bin'));
if (arg('ui')) process.env.FATHOM_UI_DIR = resolve(arg('ui'));
const {
  env, requireParts, launchBrowser, startRig, writeDaemonConfig, startFathomd, controlToken,
  stop, sleep, until, tempDir,
} = await import('./harness.mjs');

requireParts({ live: true });
const seconds = Number(arg('seconds', 30));
const phones = Number(arg('phones', 2));
const width = Number(arg('width', 320));
const height = Number(arg('height', 256));
const rateHz = Number(arg('rate', 10));
const captureMode = arg('capture', 'overlap');
const port = Number(arg('port', 18092));
const roundsWanted = Number(arg('rounds', 3));
const base = `http://127.0.0.1:${port}/`;

const pct = (a, p) => {
  const s = [...a].sort((x, y) => x - y);
  return s.length ? +s[Math.min(s.length - 1, Math.floor(p * s.length))].toFixed(1) : NaN;
};
const median = (a) => pct(a, 0.5);
const load = () => loadavg().map((x) => x.toFixed(2)).join(' ');

const dir = tempDir('fathom-measure-web');
const statsPath = join(dir, 'data', 'stats.json');
// stats.json is rewritten every 5 s; wait for a fresh one (a new frames_in) and return it with
// the time it was read.
async function freshStats(previous) {
  return until('a fresh stats.json', () => {
    try {
      const j = JSON.parse(readFileSync(statsPath, 'utf8'));
      if (previous && j.frames_in === previous.frames_in) return null;
      return { ...j, read_ms: Date.now() };
    } catch {
      return null;
    }
  }, 200);
}
// Rates over a window of whole stats.json periods: frames tracked/s, saved pairs/s, camera pairs/s.
async function rates(windowS) {
  const a = await freshStats(null);
  const a2 = await freshStats(a); // aligned on a rewrite, so both ends are fresh
  await sleep(Math.max(0, windowS * 1000 - 2500));
  const b = await freshStats(a2);
  const dt = (b.read_ms - a2.read_ms) / 1000;
  return {
    window_s: +dt.toFixed(1),
    tracked_fps: +((b.frames_tracked - a2.frames_tracked) / dt).toFixed(2),
    frames_in_per_s: +((b.frames_in - a2.frames_in) / dt).toFixed(2),
    saved_pairs_per_s: +((b.pairs_saved - a2.pairs_saved) / dt).toFixed(3),
    camera_pairs_per_s: b.camera?.pairs_per_s,
    frame_ms_median: b.stages?.frame?.median_ms,
    capture_dropped: (b.queues?.capture?.dropped ?? 0) - (a2.queues?.capture?.dropped ?? 0),
  };
}

const rig = await startRig({ dir, width, height, rateHz });
const config = writeDaemonConfig({ dir, calibration: rig.calibration, port, width, height, rateHz, captureMode });
let daemon;
let browser;
try {
  daemon = await startFathomd({ dir, config, port });
  browser = await launchBrowser({ nice: !process.argv.includes('--no-nice') });
} catch (e) {
  await stop(rig.child); // never leave a rig serving on the loopback cameras' addresses
  throw e;
}
const token = controlToken(dir);
const summary = {
  machine: `${cpus().length} × ${cpus()[0].model}`,
  rig: `${width}x${height} @ ${rateHz} Hz, capture ${captureMode}`, seconds, phones,
  browser_nice: !process.argv.includes('--no-nice'),
};
try {
  // One page starts the survey, then leaves: the "none" window has no phone at all.
  const newPhone = async () => {
    const ctx = await browser.newContext({ viewport: { width: 360, height: 740 }, isMobile: true, hasTouch: true });
    const page = await ctx.newPage();
    await page.goto(`${base}?token=${token}`);
    await until('control', () => page.evaluate(() => document.body.dataset.role === 'control'));
    return page;
  };
  const starter = await newPhone();
  await until('tracking', () => starter.evaluate(() => Array.isArray(window.fathom.status?.pose)), 1200);
  const reply = await starter.evaluate(() => window.fathom.conn.send('start'));
  if (reply.type !== 'reply') throw new Error(`start refused: ${JSON.stringify(reply)}`);
  await starter.context().close();
  await sleep(2000);

  // Rounds alternate a window without phones and one with them, so a change in the machine's
  // load hits both sides alike; medians over the rounds.
  const rounds = [];
  const trig = [];
  const pub = [];
  const link = [];
  for (let r = 0; r < roundsWanted; r++) {
    const round = { load_none: load() };
    round.none = await rates(seconds);
    const pages = [];
    for (let i = 0; i < phones; i++) pages.push(await newPhone());
    await until('in sync', async () => (await Promise.all(pages.map((p) => p.evaluate(() => document.body.dataset.synced === 'yes')))).every(Boolean), 600);
    const mark = await Promise.all(pages.map((p) => p.evaluate(() => {
      const s = window.fathom.conn.stats;
      return { bytes: s.bytesRx, n: s.latencies.length, nt: s.triggerLatencies.length, t: Date.now() };
    })));
    round.load_phones = load();
    round.phones = await rates(seconds);
    const per = await Promise.all(pages.map((p, i) => p.evaluate((m) => {
      const s = window.fathom.conn.stats;
      return {
        bytes: s.bytesRx - m.bytes, seconds: (Date.now() - m.t) / 1000,
        latencies: s.latencies.slice(m.n), trigger: s.triggerLatencies.slice(m.nt),
        points: window.fathom.pointCount, state: window.fathom.status.state,
      };
    }, mark[i])));
    for (const q of per) {
      trig.push(...q.trigger);
      pub.push(...q.latencies);
      link.push((8 * q.bytes) / q.seconds / 1000);
    }
    round.link_kbit_s_per_phone = per.map((q) => +((8 * q.bytes) / q.seconds / 1000).toFixed(1));
    round.points_at_end = per[0].points;
    round.state_at_end = per[0].state;
    rounds.push(round);
    console.error(JSON.stringify(round));
    for (const p of pages) await p.context().close();
  }
  const med = (f) => median(rounds.map(f));
  summary.rounds = rounds;
  summary.median = {
    none: { tracked_fps: med((r) => r.none.tracked_fps), saved_pairs_per_s: med((r) => r.none.saved_pairs_per_s), frame_ms: med((r) => r.none.frame_ms_median) },
    phones: { tracked_fps: med((r) => r.phones.tracked_fps), saved_pairs_per_s: med((r) => r.phones.saved_pairs_per_s), frame_ms: med((r) => r.phones.frame_ms_median) },
    link_kbit_s_per_phone: median(link),
  };
  summary.trigger_to_status_ms = { p50: median(trig), p95: pct(trig, 0.95), max: Math.max(...trig), samples: trig.length };
  summary.publish_to_status_ms = { p50: median(pub), p95: pct(pub, 0.95), samples: pub.length };
  const last = await newPhone();
  const stopReply = await last.evaluate(() => window.fathom.conn.send('stop'));
  summary.stop = stopReply.type;
} finally {
  await browser?.close();
  if (daemon) await stop(daemon);
  await stop(rig.child);
}
mkdirSync(env.artifacts, { recursive: true });
writeFileSync(join(env.artifacts, 'fathomd_web_measure.json'), JSON.stringify(summary, null, 2));
console.log(JSON.stringify(summary, null, 2));
