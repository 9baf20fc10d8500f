// Bundles the phone viewer with esbuild into a static folder fathomd serves (no CDN, no network).
// Usage: node build.mjs [--out DIR] [--dev]
import { build } from 'esbuild';
import { copyFile, mkdir, readdir, readFile, rm, writeFile } from 'node:fs/promises';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { iconPng } from './icon_png.mjs';

const here = dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);
const outIndex = args.indexOf('--out');
const out = resolve(outIndex >= 0 ? args[outIndex + 1] : join(here, 'dist'));
const dev = args.includes('--dev');

await rm(out, { recursive: true, force: true });
await mkdir(out, { recursive: true });
await build({
  entryPoints: [join(here, 'src', 'main.js')],
  bundle: true,
  format: 'esm',
  target: ['es2020', 'chrome90', 'safari14', 'firefox90'],
  minify: !dev,
  sourcemap: dev,
  outfile: join(out, 'main.js'),
  logLevel: 'warning',
  legalComments: 'linked',
});
// Static files are copied as they are.
for (const name of await readdir(join(here, 'src'))) {
  if (/\.(html|css|webmanifest|svg|png)$/.test(name)) {
    await copyFile(join(here, 'src', name), join(out, name));
  }
}
// The survey report's plots: one classic script (the report inlines it in a <script>), and its
// styles with uPlot's (fathom report reads both from this folder).
await build({
  entryPoints: [join(here, 'src', 'report.js')],
  bundle: true,
  format: 'iife',
  target: ['es2020', 'chrome90', 'safari14', 'firefox90'],
  minify: !dev,
  outfile: join(out, 'report.js'),
  logLevel: 'warning',
  legalComments: 'inline',
});
await writeFile(join(out, 'report.css'),
  (await readFile(join(here, 'node_modules', 'uplot', 'dist', 'uPlot.min.css'), 'utf8')) + '\n' +
  (await readFile(join(here, 'src', 'report.css'), 'utf8')));
// Raster icons for the PWA manifest.
for (const size of [192, 512]) await writeFile(join(out, `icon-${size}.png`), iconPng(size));
console.log(`ui_web: bundled into ${out}`);
