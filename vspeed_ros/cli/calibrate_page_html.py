"""
The single page of ``calibrate page``: HTML with its script and style inline.

No external asset (font, script, image) is loaded: the server's
Content-Security-Policy allows only this page's inline code and the frames and
JSON of the server itself. Plain JavaScript, no framework.

Image coordinates follow OpenCV: pixel ``(u, v)`` is the centre of the pixel
in column ``u``, row ``v``; a pointer at CSS offset ``(X, Y)`` from the
canvas corner at zoom ``z`` is at ``u = X / z - 0.5``, ``v = Y / z - 0.5``.
"""

PAGE_HTML = r"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>vspeed_ros: calibrate by clicking</title>
<style>
* { box-sizing: border-box; }
body { margin: 0; font: 13px/1.35 system-ui, sans-serif; color: #111; background: #eee;
       display: flex; flex-direction: column; height: 100vh; }
header { display: flex; flex-wrap: wrap; gap: 6px 14px; align-items: center; padding: 6px 10px;
         background: #243447; color: #fff; }
header label { display: inline-flex; gap: 4px; align-items: center; }
header .tools button { margin-right: 2px; }
button { font: inherit; padding: 3px 9px; border: 1px solid #889; border-radius: 3px;
         background: #f4f4f4; cursor: pointer; }
button.on { background: #ffd24d; border-color: #b88a00; font-weight: 600; }
#save { background: #2e7d32; color: #fff; border-color: #1b5e20; font-weight: 600; }
main { flex: 1; display: flex; min-height: 0; }
#view { flex: 1; overflow: auto; background: #333; }
#canvas { display: block; cursor: crosshair; }
aside { width: 450px; overflow: auto; padding: 8px 10px; background: #fafafa;
        border-left: 1px solid #ccc; }
h2 { font-size: 13px; margin: 10px 0 4px; }
table { border-collapse: collapse; width: 100%; }
td, th { padding: 1px 3px; text-align: right; border-bottom: 1px solid #e3e3e3; }
th { font-weight: 600; background: #f0f0f0; }
td input { width: 70px; font: inherit; text-align: right; }
input.invalid { background: #fdd; }
tr.bad td { background: #ffe1e1; }
tr.sel td { outline: 1px solid #1976d2; }
tr.bad td.err { color: #b00020; font-weight: 600; }
#summary div { margin: 1px 0; }
#message { margin: 6px 0; padding: 4px 6px; border-radius: 3px; white-space: pre-wrap; }
#message[data-kind="error"] { background: #fdd; color: #700; }
#message[data-kind="ok"] { background: #dfd; color: #050; }
#message[data-kind="note"] { background: #fff6d5; color: #640; }
code { font-size: 12px; word-break: break-all; }
.hint { color: #555; }
header .hint { color: #c9d3df; }
</style>
</head>
<body data-pending="0" data-ready="0">
<header>
  <span class="tools">
    <button id="tool-points" class="on" title="click: add a ground point; drag: move it">
      Ground points</button>
    <button id="tool-reference" title="two clicks: the ends of a measured distance">
      Reference</button>
    <button id="tool-roi" title="click: add a vertex of the region of interest">ROI</button>
  </span>
  <label>Zoom <select id="zoom"></select></label>
  <label id="frame-box">Frame <input id="frame" type="range" min="0" max="0" value="0">
    <span id="frame-label">0</span></label>
  <label>Grid <input id="spacing" type="number" min="0.001" step="any" value="1"
    style="width: 58px"> m</label>
  <button id="save">Save</button>
  <span id="source" class="hint"></span>
</header>
<main>
  <div id="view"><canvas id="canvas" tabindex="0"></canvas></div>
  <aside>
    <div id="message" data-kind="note">Loading...</div>
    <div id="summary"></div>
    <h2>Ground points <span class="hint">(type road x, y in metres)</span></h2>
    <table id="points">
      <thead><tr><th>#</th><th>u</th><th>v</th><th>x</th><th>y</th><th>err px</th>
        <th title="error when the point is left out of the fit">left out</th><th></th></tr>
      </thead>
      <tbody></tbody>
    </table>
    <h2>Reference distance</h2>
    <div><span id="ref-ends" class="hint">Reference tool: click its two ends.</span>
      <label>length <input id="ref-m" type="number" min="0" step="any" style="width: 70px">
        m</label> <button id="ref-clear">Clear</button></div>
    <h2>Region of interest <span class="hint">(blobs.roi)</span></h2>
    <div><button id="roi-clear">Clear</button> <code id="roi-text">none</code></div>
    <h2>Save writes</h2>
    <div id="outputs" class="hint"></div>
    <p class="hint">Circle: clicked point (green agrees, red disagrees with the others,
      grey: no road x, y yet); cross: where its road x, y falls by the calibration;
      dashed: the horizon. Delete removes the selected point or vertex.</p>
  </aside>
</main>
<script>
'use strict';
const ZOOMS = [0.25, 0.5, 0.75, 1, 1.5, 2, 3, 4, 6, 8];
const HIT_CSS_PX = 8;
const S = { width: 0, height: 0, frames: 1, zoom: 1, tool: 'points', points: [],
            ref: { ends: [], meters: null }, roi: [], sel: null, result: null,
            image: new Image(), drag: null, pending: 0 };
const $ = (id) => document.getElementById(id);
const canvas = $('canvas');
const ctx = canvas.getContext('2d');

function fmt(value, digits) {
  return (value === null || value === undefined) ? '' : Number(value).toFixed(digits);
}

function message(text, kind) {
  const box = $('message');
  box.textContent = text;
  box.dataset.kind = kind;
}

function setPending(delta) {
  S.pending += delta;
  document.body.dataset.pending = String(S.pending);
}

async function api(path, body) {
  const options = body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify(body) };
  const response = await fetch(path, options);
  const data = await response.json();
  if (!response.ok) { throw new Error(data.error || response.statusText); }
  return data;
}

// ---------------------------------------------------------------- coordinates
function toImage(event) {
  const r = canvas.getBoundingClientRect();
  const u = (event.clientX - r.left) / S.zoom - 0.5;
  const v = (event.clientY - r.top) / S.zoom - 0.5;
  return [Math.min(Math.max(u, -0.5), S.width - 0.5),
          Math.min(Math.max(v, -0.5), S.height - 0.5)];
}

function nearest(list, uv) {
  let best = null, bestD = HIT_CSS_PX;
  list.forEach((p, i) => {
    const d = Math.hypot(p[0] - uv[0], p[1] - uv[1]) * S.zoom;
    if (d <= bestD) { best = i; bestD = d; }
  });
  return best;
}

// ---------------------------------------------------------------- drawing
function layout() {
  const dpr = window.devicePixelRatio || 1;
  canvas.style.width = (S.width * S.zoom) + 'px';
  canvas.style.height = (S.height * S.zoom) + 'px';
  canvas.width = Math.round(S.width * S.zoom * dpr);
  canvas.height = Math.round(S.height * S.zoom * dpr);
  draw();
}

function polyline(run) {
  ctx.beginPath();
  run.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
  ctx.stroke();
}

// Draw a label at image point (u, v) unless it would overlap one in `taken`
// (boxes in device pixels); returns whether it was drawn.
function text(label, u, v, color, taken) {
  ctx.save();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  const dpr = window.devicePixelRatio || 1;
  const k = S.zoom * dpr;
  ctx.font = (12 * dpr) + 'px system-ui, sans-serif';
  const x = (u + 0.5) * k, y = (v + 0.5) * k;
  const box = [x - 2 * dpr, y - 12 * dpr, x + ctx.measureText(label).width + 2 * dpr,
               y + 3 * dpr];
  const clash = taken && taken.some((b) => box[0] < b[2] && b[0] < box[2] &&
                                           box[1] < b[3] && b[1] < box[3]);
  if (!clash) {
    ctx.lineWidth = 3 * dpr;
    ctx.strokeStyle = 'rgba(0, 0, 0, 0.75)';
    ctx.fillStyle = color;
    ctx.strokeText(label, x, y);
    ctx.fillText(label, x, y);
    if (taken) { taken.push(box); }
  }
  ctx.restore();
  return !clash;
}

function draw() {
  const dpr = window.devicePixelRatio || 1;
  const k = S.zoom * dpr;
  const px = 1 / S.zoom;  // one CSS pixel in image units
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  // Image pixel (u, v) is the centre of its square: shift by half a pixel.
  ctx.setTransform(k, 0, 0, k, 0.5 * k, 0.5 * k);
  ctx.imageSmoothingEnabled = S.zoom < 2;
  if (S.image.complete && S.image.naturalWidth) {
    ctx.drawImage(S.image, -0.5, -0.5, S.width, S.height);
  }
  const result = S.result;
  if (result && result.ok) {
    result.grid.forEach((line) => {
      ctx.strokeStyle = line.major ? 'rgba(255, 230, 0, 0.95)' : 'rgba(255, 160, 0, 0.6)';
      ctx.lineWidth = (line.major ? 2 : 1) * px;
      line.runs.forEach(polyline);
    });
    ctx.setLineDash([8 * px, 5 * px]);
    ctx.strokeStyle = 'rgba(0, 230, 255, 0.95)';
    ctx.lineWidth = 2 * px;
    result.horizon.forEach(polyline);
    ctx.setLineDash([]);
    const taken = [];
    result.grid.forEach((line) => {
      if (!line.major) { return; }
      let best = null;
      line.runs.forEach((run) => run.forEach((p) => {
        if (p[0] >= 0 && p[0] < S.width - 40 && p[1] >= 10 && p[1] < S.height &&
            (best === null || p[1] > best[1])) { best = p; }
      }));
      if (best) { text(line.label, best[0] + 3 * px, best[1] - 3 * px, '#ffe600', taken); }
    });
  }
  if (S.roi.length) {
    ctx.beginPath();
    S.roi.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.closePath();
    ctx.fillStyle = 'rgba(60, 120, 255, 0.15)';
    ctx.strokeStyle = 'rgba(60, 120, 255, 0.95)';
    ctx.lineWidth = 2 * px;
    ctx.fill();
    ctx.stroke();
    S.roi.forEach((p, i) => {
      ctx.fillStyle = (S.sel && S.sel.kind === 'roi' && S.sel.i === i) ? '#fff' : '#3c78ff';
      ctx.fillRect(p[0] - 3 * px, p[1] - 3 * px, 6 * px, 6 * px);
    });
  }
  const ends = S.ref.ends;
  if (ends.length) {
    ctx.strokeStyle = '#ff40ff';
    ctx.lineWidth = 2 * px;
    if (ends.length === 2) { polyline(ends); }
    ends.forEach((p) => { ctx.beginPath(); ctx.arc(p[0], p[1], 4 * px, 0, 7); ctx.stroke(); });
    if (ends.length === 2 && S.ref.meters) {
      text(S.ref.meters + ' m', (ends[0][0] + ends[1][0]) / 2, (ends[0][1] + ends[1][1]) / 2,
           '#ff80ff');
    }
  }
  S.points.forEach((p, i) => {
    const info = result && result.ok && result.points ? result.points[i] : null;
    const typed = p.x !== null && p.y !== null;
    let color = typed ? '#30e030' : '#c0c0c0';
    if (info && info.disagrees) { color = '#ff2020'; }
    const selected = S.sel && S.sel.kind === 'points' && S.sel.i === i;
    ctx.strokeStyle = color;
    ctx.lineWidth = (selected ? 3 : 2) * px;
    ctx.beginPath();
    ctx.arc(p.u, p.v, 6 * px, 0, 7);
    ctx.stroke();
    if (info && info.reprojected) {
      const [a, b] = info.reprojected;
      ctx.strokeStyle = '#00ff80';
      ctx.lineWidth = 1.5 * px;
      ctx.beginPath();
      ctx.moveTo(a - 5 * px, b); ctx.lineTo(a + 5 * px, b);
      ctx.moveTo(a, b - 5 * px); ctx.lineTo(a, b + 5 * px);
      ctx.stroke();
    }
    text(String(i), p.u + 8 * px, p.v - 8 * px, color);
  });
}

// ---------------------------------------------------------------- side panel
function rebuildTable() {
  const body = $('points').tBodies[0];
  body.textContent = '';
  S.points.forEach((p, i) => {
    const row = body.insertRow();
    row.dataset.i = String(i);
    const cells = ['i', 'u', 'v', 'x', 'y', 'err', 'loo', 'del'].map((name) => {
      const cell = row.insertCell();
      cell.className = name;
      return cell;
    });
    cells[0].textContent = String(i);
    ['x', 'y'].forEach((axis, k) => {
      const input = document.createElement('input');
      input.type = 'text';
      input.inputMode = 'decimal';
      input.dataset.i = String(i);
      input.dataset.axis = axis;
      input.value = p[axis] === null ? '' : String(p[axis]);
      input.addEventListener('change', onRoadInput);
      input.addEventListener('focus', () => { S.sel = { kind: 'points', i }; mark(); draw(); });
      cells[3 + k].appendChild(input);
    });
    const del = document.createElement('button');
    del.textContent = '\u00d7';
    del.title = 'delete this point';
    del.addEventListener('click', () => { deletePoint(i); });
    cells[7].appendChild(del);
  });
  updateTable();
}

function updateTable() {
  const body = $('points').tBodies[0];
  const result = S.result && S.result.ok ? S.result : null;
  Array.from(body.rows).forEach((row, i) => {
    const p = S.points[i];
    const info = result && result.points ? result.points[i] : null;
    row.cells[1].textContent = fmt(p.u, 2);
    row.cells[2].textContent = fmt(p.v, 2);
    row.cells[5].textContent = info ? fmt(info.error_px, 2) : '';
    row.cells[6].textContent = info ? fmt(info.left_out_px, 2) : '';
    row.classList.toggle('bad', !!(info && info.disagrees));
    ['x', 'y'].forEach((axis, k) => {
      const input = row.cells[3 + k].firstChild;
      input.placeholder = info && info.road && info.road[k] !== null ? fmt(info.road[k], 2) : '';
    });
  });
  mark();
}

function mark() {
  Array.from($('points').tBodies[0].rows).forEach((row, i) => {
    row.classList.toggle('sel', !!(S.sel && S.sel.kind === 'points' && S.sel.i === i));
  });
}

function onRoadInput(event) {
  const input = event.target;
  const p = S.points[Number(input.dataset.i)];
  const textValue = input.value.trim();
  const value = Number(textValue);
  const ok = textValue === '' || (Number.isFinite(value) && Math.abs(value) <= 1e6);
  input.classList.toggle('invalid', !ok);
  p[input.dataset.axis] = (textValue === '' || !ok) ? null : value;
  solve();
}

function summary() {
  const box = $('summary');
  box.textContent = '';
  const r = S.result;
  const lines = [];
  if (r && r.ok) {
    const origin = r.source === 'file' ? ' (from --calibration)' : '';
    lines.push('mode: ' + r.mode + origin + (r.rms_px === null ? '' :
               ', RMS ' + fmt(r.rms_px, 3) + ' px over ' + r.used + ' points'));
    if (r.camera) {
      lines.push('camera height ' + fmt(r.camera.height_m, 3) + ' m, pitch ' +
                 fmt(r.camera.pitch_deg, 2) + '\u00b0 below the horizon');
    } else {
      lines.push('no camera pose (homography: give intrinsics for height and pitch)');
    }
    if (r.scale !== 1) { lines.push('reference distance: ctod = ' + fmt(r.scale, 6)); }
    if (!r.horizon.length) { lines.push('horizon: outside the view'); }
    const bad = r.points.map((p, i) => (p.disagrees ? i : null)).filter((i) => i !== null);
    if (bad.length) { lines.push('points that disagree: ' + bad.join(', ')); }
  }
  lines.forEach((line) => {
    const div = document.createElement('div');
    div.textContent = line;
    box.appendChild(div);
  });
  const ends = S.ref.ends;
  $('ref-ends').textContent = ends.length ? ends.map((p) => '(' + fmt(p[0], 1) + ', ' +
    fmt(p[1], 1) + ')').join(' \u2013 ') : 'Reference tool: click its two ends.';
  const roiText = r && r.roi_param ? r.roi_param : (S.roi.length ? '' : 'none');
  $('roi-text').textContent = roiText;
}

// ---------------------------------------------------------------- solving
function requestBody() {
  const ends = S.ref.ends;
  return {
    points: S.points.map((p) => ({ pixel: [p.u, p.v],
      world: (p.x !== null && p.y !== null) ? [p.x, p.y] : null })),
    reference: (ends.length === 2 && S.ref.meters > 0) ?
      { pixels: ends, meters: S.ref.meters } : null,
    roi: S.roi.length >= 3 ? S.roi : [],
    spacing: Number($('spacing').value) || 1,
  };
}

let solving = false, again = false;
async function solve() {
  if (solving) { again = true; return; }
  solving = true;
  setPending(1);
  try {
    const r = await api('/api/solve', requestBody());
    S.result = r;
    if (r.ok) {
      message(r.note || 'solved', r.note ? 'note' : 'ok');
    } else {
      message(r.error, 'note');
    }
  } catch (err) {
    S.result = null;
    message(String(err.message || err), 'error');
  } finally {
    solving = false;
    updateTable();
    summary();
    draw();
    setPending(-1);
    if (again) { again = false; solve(); }
  }
}

async function save() {
  setPending(1);
  try {
    const r = await api('/api/save', requestBody());
    S.result = r;
    message('saved: ' + r.written.join(', '), 'ok');
    updateTable();
    summary();
    draw();
  } catch (err) {
    message(String(err.message || err), 'error');
  } finally {
    setPending(-1);
  }
}

// ---------------------------------------------------------------- editing
function deletePoint(i) {
  S.points.splice(i, 1);
  S.sel = null;
  rebuildTable();
  solve();
}

function listFor(tool) {
  if (tool === 'points') { return S.points.map((p) => [p.u, p.v]); }
  if (tool === 'reference') { return S.ref.ends; }
  return S.roi;
}

function moveTo(sel, uv) {
  if (sel.kind === 'points') {
    S.points[sel.i].u = uv[0];
    S.points[sel.i].v = uv[1];
  } else if (sel.kind === 'reference') {
    S.ref.ends[sel.i] = uv;
  } else {
    S.roi[sel.i] = uv;
  }
}

canvas.addEventListener('pointerdown', (event) => {
  if (event.button !== 0) { return; }
  canvas.focus();
  const uv = toImage(event);
  const hit = nearest(listFor(S.tool), uv);
  if (hit !== null) {
    S.sel = { kind: S.tool, i: hit };
  } else if (S.tool === 'points') {
    S.points.push({ u: uv[0], v: uv[1], x: null, y: null });
    S.sel = { kind: 'points', i: S.points.length - 1 };
    rebuildTable();
    solve();
  } else if (S.tool === 'reference') {
    if (S.ref.ends.length >= 2) { S.ref.ends = []; }
    S.ref.ends.push(uv);
    S.sel = { kind: 'reference', i: S.ref.ends.length - 1 };
    summary();
    if (S.ref.ends.length === 2) { solve(); }
  } else {
    S.roi.push(uv);
    S.sel = { kind: 'roi', i: S.roi.length - 1 };
    if (S.roi.length >= 3) { solve(); } else { summary(); }
  }
  S.drag = { sel: S.sel, moved: false };
  canvas.setPointerCapture(event.pointerId);
  mark();
  draw();
});

canvas.addEventListener('pointermove', (event) => {
  if (!S.drag) { return; }
  moveTo(S.drag.sel, toImage(event));
  S.drag.moved = true;
  if (S.drag.sel.kind === 'points') { updateTable(); }
  draw();
});

canvas.addEventListener('pointerup', () => {
  const drag = S.drag;
  S.drag = null;
  if (drag && drag.moved) { solve(); }
});

canvas.addEventListener('keydown', (event) => {
  if ((event.key !== 'Delete' && event.key !== 'Backspace') || !S.sel) { return; }
  event.preventDefault();
  const sel = S.sel;
  if (sel.kind === 'points') { deletePoint(sel.i); return; }
  if (sel.kind === 'reference') { S.ref.ends = []; } else { S.roi.splice(sel.i, 1); }
  S.sel = null;
  solve();
});

function setTool(tool) {
  S.tool = tool;
  ['points', 'reference', 'roi'].forEach((name) => {
    $('tool-' + name).classList.toggle('on', name === tool);
  });
}

['points', 'reference', 'roi'].forEach((name) => {
  $('tool-' + name).addEventListener('click', () => setTool(name));
});
$('ref-m').addEventListener('change', (event) => {
  const value = Number(event.target.value);
  const ok = Number.isFinite(value) && value > 0;
  event.target.classList.toggle('invalid', event.target.value !== '' && !ok);
  S.ref.meters = ok ? value : null;
  solve();
});
$('ref-clear').addEventListener('click', () => {
  S.ref = { ends: [], meters: S.ref.meters };
  solve();
});
$('roi-clear').addEventListener('click', () => { S.roi = []; S.sel = null; solve(); });
$('spacing').addEventListener('change', solve);
$('save').addEventListener('click', save);
$('zoom').addEventListener('change', (event) => {
  S.zoom = Number(event.target.value);
  layout();
});

function loadFrame(index) {
  setPending(1);
  const image = new Image();
  image.onload = () => { S.image = image; draw(); setPending(-1); };
  image.onerror = () => { message('frame ' + index + ' cannot be shown', 'error');
                          setPending(-1); };
  image.src = '/api/frame?index=' + index;
}

$('frame').addEventListener('input', (event) => {
  $('frame-label').textContent = event.target.value + ' / ' + (S.frames - 1);
});
$('frame').addEventListener('change', (event) => loadFrame(Number(event.target.value)));

// ---------------------------------------------------------------- start
async function start() {
  const state = await api('/api/state');
  S.width = state.width;
  S.height = state.height;
  S.frames = state.frames;
  S.points = state.points.map((p) => ({ u: p.pixel[0], v: p.pixel[1],
                                         x: p.world ? p.world[0] : null,
                                         y: p.world ? p.world[1] : null }));
  if (state.reference) {
    S.ref = { ends: state.reference.pixels, meters: state.reference.meters };
    $('ref-m').value = String(state.reference.meters);
  }
  S.roi = state.roi;
  $('source').textContent = state.source + ' \u2013 ' + state.width + 'x' + state.height +
    ', ' + state.mode.replace(/_/g, ' ');
  const out = state.outputs;
  $('outputs').textContent = [out.calibration, out.points, out.roi].filter((p) => p)
    .join(', ') + (out.roi ? '' : ' (start with --roi-output to save the ROI as a file)');
  $('frame').max = String(state.frames - 1);
  $('frame-label').textContent = '0 / ' + (state.frames - 1);
  $('frame-box').style.display = state.frames > 1 ? '' : 'none';
  const available = Math.max(200, $('view').clientWidth - 4);
  let fit = ZOOMS[0];
  ZOOMS.forEach((z) => { if (z <= 1 && state.width * z <= available) { fit = z; } });
  ZOOMS.forEach((z) => {
    const option = document.createElement('option');
    option.value = String(z);
    option.textContent = (z * 100) + ' %';
    option.selected = z === fit;
    $('zoom').appendChild(option);
  });
  S.zoom = fit;
  layout();
  loadFrame(0);
  rebuildTable();
  await solve();
  document.body.dataset.ready = '1';
}

start().catch((err) => message('cannot start: ' + (err.message || err), 'error'));
</script>
</body>
</html>
"""
