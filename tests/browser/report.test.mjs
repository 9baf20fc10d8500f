// The survey report in Chromium: `fathom replay` surveys the rendered tunnel fixture, `fathom
// quicklook` adds its previews, `fathom report` writes report.html, which must render its plots
// and show the previews from a file:// URL (no network) with no console error; then fathomd
// (replay backend, idle) serves the same survey's report at
// /api/surveys/<name>/report.html under its CSP, and refuses it for a survey still open.
// Screenshots: build/tests/artifacts/report*.png. Exit 77 when chromium is absent.
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { cpSync, existsSync, mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { test } from 'node:test';
import { controlToken, env, launchBrowser, requireParts, startFathomd, stop, tempDir } from './harness.mjs';

requireParts({ live: true });
const fixture = process.env.FATHOM_REPORT_DATASET;
const port = Number(process.env.FATHOM_REPORT_PORT || 18084);
mkdirSync(env.artifacts, { recursive: true });

function run(args) {
  const r = spawnSync(join(env.bin, 'fathom'), args, { encoding: 'utf8' });
  assert.equal(r.status, 0, `fathom ${args.join(' ')}:\n${r.stdout}${r.stderr}`);
  return r.stdout;
}

async function renders(browser, url, screenshot) {
  const page = await browser.newPage({ viewport: { width: 1000, height: 900 } });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(e.message));
  const requests = [];
  page.on('request', (r) => requests.push(r.url()));
  const res = await page.goto(url);
  if (!url.startsWith('file:')) assert.equal(res.status(), 200);
  await page.waitForSelector('body[data-rendered="yes"]', { timeout: 30000 });
  const canvases = await page.locator('canvas').count();
  assert.ok(canvases >= 9, `expected every plot drawn, got ${canvases} canvases`);
  assert.match(await page.locator('#summary').innerText(), /pairs saved/);
  // fathom quicklook's previews (PNG data URLs; fathomd's CSP allows img-src data:), decoded.
  for (const id of ['#quicklook-height', '#quicklook-ortho']) {
    const size = await page.locator(id).evaluate((img) => (img.complete ? img.naturalWidth : 0));
    assert.ok(size > 0, `${id} not shown`);
  }
  await page.screenshot({ path: join(env.artifacts, screenshot), fullPage: true });
  assert.deepEqual(errors, [], `console errors: ${errors.join('\n')}`);
  assert.deepEqual(requests.filter((u) => u !== url), [], 'the report fetched something');
  await page.close();
}

test('fathom report renders offline; fathomd serves it for a closed survey only', async () => {
  assert.ok(fixture && existsSync(fixture), `FATHOM_REPORT_DATASET (${fixture}) is missing`);
  const dir = tempDir('fathom-report');
  const survey = join(dir, 'data', 'surveys', 'tunnel-replay');
  mkdirSync(join(dir, 'data', 'surveys'), { recursive: true });
  run(['replay', fixture, '--out', survey]);
  console.log(run(['quicklook', survey, '--quiet']).trim());
  const html = join(env.artifacts, 'report.html');
  console.log(run(['report', survey, '--out', html, '--ui', env.uiDir]).trim());
  const text = readFileSync(html, 'utf8');
  assert.doesNotMatch(text, /(src|href)="https?:/, 'the report links to the network');

  const browser = await launchBrowser();
  try {
    await renders(browser, `file://${html}`, 'report.png');

    // fathomd on the replay backend with survey_only: idle (no survey is started), serving.
    const open = join(dir, 'data', 'surveys', 'still-open');
    cpSync(survey, open, { recursive: true });
    const meta = JSON.parse(readFileSync(join(open, 'survey.json'), 'utf8'));
    meta.closed = false;
    writeFileSync(join(open, 'survey.json'), JSON.stringify(meta));
    const config = join(dir, 'fathom.yaml');
    writeFileSync(config, ['device:', '  name: report-test', `  data_dir: ${join(dir, 'data')}`,
      'cameras:', '  backend: replay', `  calibration: ${join(fixture, 'rig.yaml')}`, '  replay:',
      `    path: ${fixture}`, '    survey_only: true',
      'web:', `  port: ${port}`, '  bind: 127.0.0.1', ''].join('\n'));
    const daemon = await startFathomd({ dir, config, port });
    try {
      const token = controlToken(dir);
      const base = `http://127.0.0.1:${port}/api/surveys`;
      assert.equal((await fetch(`${base}/tunnel-replay/report.html`)).status, 401);
      const busy = await fetch(`${base}/still-open/report.html?token=${token}`);
      assert.equal(busy.status, 409, await busy.text());
      assert.equal((await fetch(`${base}/nothing-here/report.html?token=${token}`)).status, 404);
      await renders(browser, `${base}/tunnel-replay/report.html?token=${token}`, 'report_fathomd.png');
    } finally {
      await stop(daemon);
    }
  } finally {
    await browser.close();
    rmSync(dir, { recursive: true, force: true });
  }
});
