// The survey report's plots (fathom report SURVEY; fathomd's /api/surveys/<name>/report.html):
// reads the data `fathom::SurveyReportHtml` embeds (#fathom-report-data, docs/formats.md
// "Survey report") and draws it with uPlot. Bundled by build.mjs into report.js, which the
// report inlines, so the file opens with no network.
import uPlot from 'uplot';

const data = JSON.parse(document.getElementById('fathom-report-data').textContent);
const WIDTH = Math.min(900, Math.max(320, document.body.clientWidth - 32));
const COLOURS = { ok: '#1ec83c', fast: '#e62828', saved: '#111111', target: '#8a2be2',
  low: '#2a5aff', mid: '#1ec83c', high: '#e0a000', one: '#e62828' };

function section(title, note) {
  const el = document.createElement('section');
  const h = document.createElement('h2');
  h.textContent = title;
  el.appendChild(h);
  if (note) {
    const p = document.createElement('p');
    p.className = 'note';
    p.textContent = note;
    el.appendChild(p);
  }
  document.getElementById('plots').appendChild(el);
  return el;
}

// Mode-2 (x–y) series drawn as dots or a polyline straight onto uPlot's canvas.
function xyPaths(kind, size) {
  return (u, seriesIdx) => {
    const s = u.series[seriesIdx];
    const [xs, ys] = u.data[seriesIdx];
    const ctx = u.ctx;
    ctx.save();
    ctx.beginPath();
    ctx.rect(u.bbox.left, u.bbox.top, u.bbox.width, u.bbox.height);
    ctx.clip();
    ctx.fillStyle = s._stroke;
    ctx.strokeStyle = s._stroke;
    ctx.lineWidth = 1.5 * devicePixelRatio;
    const r = size * devicePixelRatio;
    ctx.beginPath();
    for (let i = 0; i < xs.length; i++) {
      const x = u.valToPos(xs[i], 'x', true);
      const y = u.valToPos(ys[i], 'y', true);
      if (kind === 'line') (i === 0 ? ctx.moveTo(x, y) : ctx.lineTo(x, y));
      else ctx.rect(x - r / 2, y - r / 2, r, r);
    }
    kind === 'line' ? ctx.stroke() : ctx.fill();
    ctx.restore();
    return null;
  };
}

// An x–y plot with equal axis units (plan and side views, coverage).
function xyPlot(el, title, xLabel, yLabel, layers) {
  let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity;
  for (const l of layers) {
    for (const v of l.x) { xmin = Math.min(xmin, v); xmax = Math.max(xmax, v); }
    for (const v of l.y) { ymin = Math.min(ymin, v); ymax = Math.max(ymax, v); }
  }
  if (!isFinite(xmin)) { xmin = ymin = -1; xmax = ymax = 1; }
  const height = 360;
  const span = Math.max(xmax - xmin, (ymax - ymin) * (WIDTH - 60) / (height - 60), 0.1) * 1.05;
  const cx = (xmin + xmax) / 2, cy = (ymin + ymax) / 2;
  const yspan = span * (height - 60) / (WIDTH - 60);
  const opts = {
    title, mode: 2, width: WIDTH, height,
    scales: { x: { time: false, range: [cx - span / 2, cx + span / 2] },
      y: { range: [cy - yspan / 2, cy + yspan / 2] } },
    axes: [{ label: xLabel }, { label: yLabel }],
    legend: { live: false },
    cursor: { show: false },
    series: [{}, ...layers.map((l) => ({ label: l.label, stroke: l.colour,
      paths: xyPaths(l.kind || 'dots', l.size || 3), points: { show: false },
      facets: [{ scale: 'x', auto: false }, { scale: 'y', auto: false }] }))],
  };
  return new uPlot(opts, [null, ...layers.map((l) => [l.x, l.y])], el);
}

// Timelines over the survey's seconds.
function timeline(el, title, t, series, yLabel) {
  const opts = {
    title, width: WIDTH, height: 200,
    scales: { x: { time: false } },
    axes: [{ label: 's' }, { label: yLabel }],
    series: [{ label: 't (s)' }, ...series.map((s) => ({ label: s.label, stroke: s.colour,
      width: 1.5, points: { show: false }, scale: s.scale || 'y' }))],
  };
  if (series.some((s) => s.scale === 'y2')) {
    opts.axes.push({ scale: 'y2', side: 1, grid: { show: false }, label: series.find((s) => s.scale === 'y2').label });
  }
  return new uPlot(opts, [t, ...series.map((s) => s.values)], el);
}

function histogram(el, h) {
  const bars = uPlot.paths.bars({ size: [0.9, 100] });
  const opts = {
    title: `GSD of the sparse points (mm/px); target ${h.gsd_min_mm}–${h.gsd_max_mm} mm`,
    width: WIDTH, height: 220,
    scales: { x: { time: false } },
    axes: [{ label: 'GSD (mm/px)' }, { label: 'points' }],
    series: [{ label: 'GSD (mm)' },
      { label: 'points', fill: '#1ec83c88', stroke: '#1ec83c', paths: bars, points: { show: false } }],
    hooks: { draw: [(u) => {
      const ctx = u.ctx;
      ctx.save();
      ctx.strokeStyle = '#2a5aff';
      ctx.setLineDash([6, 4]);
      for (const g of [h.gsd_min_mm, h.gsd_max_mm]) {
        const x = u.valToPos(g, 'x', true);
        ctx.beginPath();
        ctx.moveTo(x, u.bbox.top);
        ctx.lineTo(x, u.bbox.top + u.bbox.height);
        ctx.stroke();
      }
      ctx.restore();
    }] },
  };
  return new uPlot(opts, [h.centres_mm, h.counts], el);
}

function table(el, header, rows) {
  const t = document.createElement('table');
  const tr = document.createElement('tr');
  for (const h of header) {
    const th = document.createElement('th');
    th.textContent = h;
    tr.appendChild(th);
  }
  t.appendChild(tr);
  for (const row of rows) {
    const r = document.createElement('tr');
    for (const c of row) {
      const td = document.createElement('td');
      td.textContent = c;
      r.appendChild(td);
    }
    t.appendChild(r);
  }
  el.appendChild(t);
}

function draw() {
  const tr = data.trajectory;
  const pick = (idx, arr) => idx.map((i) => arr[i]);
  const ok = [], fast = [];
  tr.speed_mps.forEach((v, i) => ((tr.v_max_mps[i] > 0 && v > tr.v_max_mps[i]) ? fast : ok).push(i));
  const saved = data.saved;
  const targets = saved.label.map((l, i) => (l && !l.startsWith('mark') ? i : -1)).filter((i) => i >= 0);

  const plan = section('Trajectory, plan view',
    'Seen from above (x right, z forward of the first pair); frames coloured by speed against the allowed speed, saved pairs black.');
  xyPlot(plan, 'plan (x, z)', 'x (m)', 'z (m)', [
    { label: 'path', x: tr.x, y: tr.z, colour: '#999999', kind: 'line' },
    { label: 'within v_max', x: pick(ok, tr.x), y: pick(ok, tr.z), colour: COLOURS.ok, size: 2 },
    { label: 'too fast', x: pick(fast, tr.x), y: pick(fast, tr.z), colour: COLOURS.fast, size: 3 },
    { label: 'saved pairs', x: saved.x, y: saved.z, colour: COLOURS.saved, size: 5 },
    { label: 'targets', x: pick(targets, saved.x), y: pick(targets, saved.z), colour: COLOURS.target, size: 8 },
  ]);
  const side = section('Trajectory, side view', 'x against height (−y of the first pair).');
  xyPlot(side, 'side (x, −y)', 'x (m)', '−y (m)', [
    { label: 'path', x: tr.x, y: tr.y.map((v) => -v), colour: '#999999', kind: 'line' },
    { label: 'saved pairs', x: saved.x, y: saved.y.map((v) => -v), colour: COLOURS.saved, size: 5 },
  ]);

  histogram(section('GSD histogram', 'Mean GSD of each sparse point; dashed: the target range.'), data.gsd_histogram);

  const cov = data.coverage;
  const layers = cov.classes.map((c, k) => ({ label: c.label, x: c.x, y: c.z,
    colour: [COLOURS.one, COLOURS.high, COLOURS.low, COLOURS.mid][k], size: 2 }));
  xyPlot(section('Coverage', 'Sparse points seen from above, by how many saved pairs observe them.'),
    'coverage by multiplicity', 'x (m)', 'z (m)', layers);

  const tl = section('Timelines', 'Over the survey, trusted frames only.');
  timeline(tl, 'speed', tr.t_s, [
    { label: 'speed (m/s)', values: tr.speed_mps, colour: '#333333' },
    { label: 'v_max (m/s)', values: tr.v_max_mps, colour: COLOURS.fast }], 'm/s');
  timeline(tl, 'predicted blur', tr.t_s, [
    { label: 'blur (px)', values: tr.blur_px, colour: '#c05000' }], 'px');
  timeline(tl, 'exposure and gain', tr.t_s, [
    { label: 'exposure (µs)', values: tr.exposure_us, colour: '#0050c0' },
    { label: 'gain (dB)', values: tr.gain_db, colour: '#c000c0', scale: 'y2' }], 'µs');
  timeline(tl, 'distance and GSD', tr.t_s, [
    { label: 'distance (m)', values: tr.distance_m, colour: '#007070' },
    { label: 'GSD (mm)', values: tr.gsd_mm, colour: '#1ec83c', scale: 'y2' }], 'm');
  timeline(tl, 'tracking', tr.t_s, [
    { label: 'confidence', values: tr.confidence, colour: '#333333' },
    { label: 'state (1 tracking, 0.5 relocalized, 0 lost)', values: tr.state_level, colour: COLOURS.fast }], '');

  const gaps = section('Gaps', data.gaps.note);
  table(gaps, ['what', 'where / when', 'extent'], data.gaps.rows.map((g) => [g.what, g.where, g.extent]));
  document.body.dataset.rendered = 'yes';
}

draw();
