// Shared by the browser tests and the measurement script: starts fathom-web-standin and
// Debian's chromium (through playwright-core from ui_web/node_modules).
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import { existsSync, mkdtempSync } from 'node:fs';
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
};

// Exits 77 (ctest: skipped) when a part the test needs is absent here.
export function requireParts() {
  for (const [what, path] of [['chromium', env.chromium], ['the stand-in', env.standin],
    ['the built viewer', join(env.uiDir, 'index.html')]]) {
    if (!existsSync(path)) {
      console.log(`skipped: ${what} (${path}) is missing`);
      process.exit(77);
    }
  }
}

export function loadPlaywright() {
  return require('playwright-core');
}

export async function launchBrowser() {
  const { chromium } = loadPlaywright();
  return chromium.launch({
    executablePath: env.chromium,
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

// Polls fn() until it returns a truthy value (each poll is a page round trip, not a timing
// assertion); throws with `what` after `tries`.
export async function until(what, fn, tries = 300, everyMs = 100) {
  for (let i = 0; i < tries; i++) {
    const v = await fn();
    if (v) return v;
    await sleep(everyMs);
  }
  throw new Error(`timed out waiting for ${what}`);
}
