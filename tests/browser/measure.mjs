// Measures the web link through fathom-web-standin and headless chromium (not a test; for the
// issue note): status latency publish→browser (p50/p95), average link use per phone with a
// growing cloud, and the publisher's cost with N phones against none.
// Usage: node tests/browser/measure.mjs [--seconds 30] [--phones 4] [--port 18090]
import { readFileSync, writeFileSync, mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { cpus, loadavg } from 'node:os';
import { env, requireParts, launchBrowser, startStandin, tempDir, until } from './harness.mjs';

requireParts();
const arg = (name, d) => {
  const i = process.argv.indexOf(`--${name}`);
  return i >= 0 ? Number(process.argv[i + 1]) : d;
};
const seconds = arg('seconds', 30);
const phones = arg('phones', 4);
const port = arg('port', 18090);
const statusHz = arg('status-hz', 10);
const thumbHz = arg('thumb-hz', 2);
const pointsPerS = arg('points-per-s', 300);
const TOKEN = 'measure0123456789abcdef';

// CPU seconds (user + system) the process has used so far, from /proc.
function cpuSeconds(pid) {
  const fields = readFileSync(`/proc/${pid}/stat`, 'utf8').split(') ')[1].split(' ');
  return (Number(fields[11]) + Number(fields[12])) / 100;
}

function runStandin(statsFile) {
  return startStandin({
    port, token: TOKEN, surveysDir: tempDir('fathom-measure'),
    extra: ['--stats-file', statsFile, '--status-hz', String(statusHz),
      '--thumb-hz', String(thumbHz), '--points-per-s', String(pointsPerS)],
  });
}
const exited = (child) => new Promise((r) => (child.exitCode !== null ? r() : child.on('exit', r)));
const pct = (a, p) => {
  const s = [...a].sort((x, y) => x - y);
  return s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : NaN;
};

const out = tempDir('fathom-measure-stats');
// 1. No phones.
let child = await runStandin(join(out, 'none.json'));
child.removeAllListeners('exit');
let cpu0 = cpuSeconds(child.pid);
await new Promise((r) => setTimeout(r, seconds * 1000));
const noneCpuPercent = (100 * (cpuSeconds(child.pid) - cpu0)) / seconds;
child.kill('SIGTERM');
await exited(child);
const none = JSON.parse(readFileSync(join(out, 'none.json'), 'utf8'));

// 2. N phones for the same time.
const browser = await launchBrowser();
child = await runStandin(join(out, 'phones.json'));
child.removeAllListeners('exit');
const pages = [];
for (let i = 0; i < phones; i++) {
  const ctx = await browser.newContext({ viewport: { width: 360, height: 740 }, isMobile: true, hasTouch: true });
  const page = await ctx.newPage();
  await page.goto(`http://127.0.0.1:${port}/?token=${TOKEN}`);
  pages.push(page);
}
await until('connected', async () => (await Promise.all(pages.map((p) => p.evaluate(() => document.body.dataset.link === 'open')))).every(Boolean));
const results = [];
const startedAt = Date.now();
cpu0 = cpuSeconds(child.pid);
const before = await Promise.all(pages.map((p) => p.evaluate(() => ({ bytes: window.fathom.conn.stats.bytesRx, n: window.fathom.conn.stats.latencies.length }))));
await new Promise((r) => setTimeout(r, seconds * 1000));
const phonesCpuPercent = (100 * (cpuSeconds(child.pid) - cpu0)) / ((Date.now() - startedAt) / 1000);
for (const [i, page] of pages.entries()) {
  results.push(await page.evaluate(() => {
    const s = window.fathom.conn.stats;
    return { bytes: s.bytesRx, latencies: s.latencies.slice(), points: window.fathom.pointCount };
  }));
  // Over the measuring window only (the snapshot at connection is not in it).
  results[i].bytes -= before[i].bytes;
  results[i].seconds = (Date.now() - startedAt) / 1000;
  results[i].latencies = results[i].latencies.slice(before[i].n);
}
child.kill('SIGTERM');
await exited(child);
await browser.close();
const withPhones = JSON.parse(readFileSync(join(out, 'phones.json'), 'utf8'));

const latencies = results.flatMap((r) => r.latencies);
const summary = {
  machine: `${cpus().length} × ${cpus()[0].model}, load ${loadavg().map((x) => x.toFixed(1)).join(' ')}`,
  seconds, phones, status_hz: statusHz, thumb_hz: thumbHz, points_per_s: pointsPerS,
  status_latency_ms: { p50: pct(latencies, 0.5), p95: pct(latencies, 0.95), max: Math.max(...latencies), samples: latencies.length },
  link_kbit_s_per_phone: results.map((r) => +(8 * r.bytes / r.seconds / 1000).toFixed(1)),
  points_at_end: results.map((r) => r.points),
  publisher_none: { cpu_percent_window: +noneCpuPercent.toFixed(2), publish_us_mean: none.publish_us_mean, publish_us_p95: none.publish_us_p95 },
  publisher_phones: { cpu_percent_window: +phonesCpuPercent.toFixed(2), publish_us_mean: withPhones.publish_us_mean, publish_us_p95: withPhones.publish_us_p95 },
  server_bytes_sent_per_phone: withPhones.clients.map((c) => c.bytes_sent),
  elapsed_s: (Date.now() - startedAt) / 1000,
};
mkdirSync(env.artifacts, { recursive: true });
writeFileSync(join(env.artifacts, 'web_measure.json'), JSON.stringify(summary, null, 2));
console.log(JSON.stringify(summary, null, 2));
