// The H4 panel's page: frames from /api/stream (Server-Sent Events, or /api/state polled
// where EventSource is missing), orders as JSON POSTs to /api/<order>. Wire units are SI
// (m, rad, s, V); the page shows mm and degrees like the paper.
'use strict';

const MM = 1000.0;
const DEG = 180.0 / Math.PI;
const STALE_MS = 2000;  // no frame for this long: the panel itself does not answer

const view = {  // also window.h4panel, for tests and the curious
  frames: 0, lastFrameAt: 0, cursor: 0, paramsVersion: -1, rows: [], window: 10,
  params: [], state: null, controllerUp: false, draws: 0, messages: [], robotDraws: 0,
};
window.h4panel = view;

const $ = (id) => document.getElementById(id);
const fmt = (v, k, digits) => (v === null || v === undefined ? '–' : (v * k).toFixed(digits));

// Every change of the page costs the browser a style, layout and paint pass: write only what
// changed (a frame where nothing moved costs nearly nothing).
function setText(id, text) {
  const el = $(id);
  if (el.textContent !== text) el.textContent = text;
}

function setClass(el, name) {
  if (el.className !== name) el.className = name;
}

// --- frames ------------------------------------------------------------------------------
function apply(frame) {
  view.frames += 1;
  view.lastFrameAt = performance.now();
  view.cursor = frame.cursor;
  view.window = frame.window;
  view.controllerUp = frame.controller.up;
  view.state = frame.state;
  // Up with encoder samples: ready. Up without: the message says why an enable is refused.
  const ready = frame.controller.up && frame.controller.samples !== false;
  setText('controller-status', ready ? 'controller answers' : frame.controller.message);
  setClass($('controller-status'), 'status ' + (ready ? 'up' : frame.controller.up ? 'waiting' : 'gone'));
  showState(frame.state, frame.faults, frame.loop_stats);
  for (const r of frame.rows) view.rows.push(r);
  const newest = view.rows.length ? view.rows[view.rows.length - 1][0] : 0;
  let drop = 0;
  while (drop < view.rows.length && view.rows[drop][0] < newest - view.window) drop += 1;
  if (drop) view.rows.splice(0, drop);
  if (frame.params !== undefined) {
    view.params = frame.params;
    view.paramsVersion = frame.params_version;
    showParams(frame.params);
  }
  showRecording(frame.recording);
  if (frame.robot && frame.views) drawRobot(frame.robot, frame.views);
  requestDraw();
}

function showState(s, faults, stats) {
  const mode = $('mode');
  const name = s ? s.mode : '—';
  setText('mode', name);
  setClass(mode, 'mode ' + name);
  const x = s ? s.x : [null, null, null, null];
  const xd = s ? s.x_desired : [null, null, null, null];
  setText('pose-x', fmt(x[0], MM, 3)); setText('pose-y', fmt(x[1], MM, 3));
  setText('pose-z', fmt(x[2], MM, 3)); setText('pose-theta', fmt(x[3], DEG, 3));
  setText('pose-tool', fmt(s ? s.tool_angle : null, DEG, 3));
  setText('goal-x', fmt(xd[0], MM, 3)); setText('goal-y', fmt(xd[1], MM, 3));
  setText('goal-z', fmt(xd[2], MM, 3)); setText('goal-theta', fmt(xd[3], DEG, 3));
  for (let i = 0; i < 4; i += 1) {
    setText('q' + (i + 1), fmt(s ? s.q[i] : null, DEG, 3));
    setText('v' + (i + 1), fmt(s ? s.voltage[i] : null, 1, 3));
  }
  let ep = null;
  let et = null;
  if (s && x.every((v) => v !== null) && xd.every((v) => v !== null)) {
    ep = Math.hypot(x[0] - xd[0], x[1] - xd[1], x[2] - xd[2]);
    et = Math.abs(x[3] - xd[3]);
  }
  setText('err-pos', fmt(ep, MM, 3)); setText('err-theta', fmt(et, DEG, 3));
  setText('loop', stats
    ? `${stats.cycles} cycles, ${stats.overruns} overruns; lateness p50 ${fmt(stats.lateness_p50, 1e6, 0)}`
      + ` / p99 ${fmt(stats.lateness_p99, 1e6, 0)} / max ${fmt(stats.lateness_max, 1e6, 0)} µs;`
      + ` compute p99 ${fmt(stats.compute_p99, 1e6, 0)} µs`
    : '–');
  const text = faults === null || faults === undefined ? '–' : (faults.length ? faults.join('; ') : 'none');
  setText('faults', text);
  setClass($('faults'), faults && faults.length ? 'active' : '');
}

function showParams(params) {
  const body = document.createElement('tbody');
  for (const p of params) {
    if (p.name === 'control_mode') {
      setText('mode-current', `now ${p.value}`);
      continue;
    }
    const tr = document.createElement('tr');
    tr.title = p.description;
    const name = document.createElement('td');
    name.textContent = p.name;
    const value = document.createElement('td');
    value.textContent = String(p.value);
    value.id = 'gain-' + p.name;
    const edit = document.createElement('td');
    const input = document.createElement('input');
    input.id = 'gain-input-' + p.name;
    input.placeholder = String(p.value);
    const button = document.createElement('button');
    button.type = 'button';
    button.textContent = 'Set';
    button.id = 'gain-set-' + p.name;
    const reason = document.createElement('td');
    reason.className = 'reason';
    reason.id = 'gain-reason-' + p.name;
    const old = $(reason.id);
    if (old) reason.textContent = old.textContent;
    button.addEventListener('click', async () => {
      const result = await order('param', { name: p.name, value: input.value });
      reason.textContent = result.ok ? '' : result.message;
      if (result.ok) input.value = '';
    });
    edit.append(input, ' ', button);
    tr.append(name, value, edit, reason);
    body.append(tr);
  }
  $('gains').replaceChildren(body);
}

function showRecording(rec) {
  const can = { 'btn-record-start': rec.available && !rec.recording,
                'btn-record-stop': rec.available && !!rec.recording };
  for (const [id, enabled] of Object.entries(can)) {
    if ($(id).disabled === enabled) $(id).disabled = !enabled;
  }
  setText('recording-status', rec.message);
}

// --- the robot: top and side views (SVG) ------------------------------------------------
// The server sends the skeleton's 3-D segments (m, base frame, z up); each view draws two of
// the axes, in mm, up the page. Only attributes that changed are written.
const SVG_NS = 'http://www.w3.org/2000/svg';
const VIEW_AXES = { top: [0, 1], side: [0, 2] };
const VIEW_TITLES = { top: 'top (x-y)', side: 'side (x-z)' };
const LINK_GROUPS = ['base', 'rods', 'arms', 'lateral', 'bar', 'tool'];
const robotViews = {};

function svgEl(kind, attrs, parent) {
  const el = document.createElementNS(SVG_NS, kind);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  parent.append(el);
  return el;
}

function setAttr(el, name, value) {
  if (el.getAttribute(name) !== value) el.setAttribute(name, value);
}

function buildRobotViews(boxes) {
  ['top', 'side'].forEach((name, k) => {
    const g = $('view-' + name);
    g.replaceChildren();
    const [u0, v0, u1, v1] = boxes[name];
    const x = 10 + k * 495;
    svgEl('rect', { class: 'frame', x, y: 22, width: 485, height: 400 }, g);
    svgEl('text', { class: 'label', x: x + 6, y: 16 }, g).textContent = VIEW_TITLES[name];
    const box = [u0 * MM, -v1 * MM, (u1 - u0) * MM, (v1 - v0) * MM].map((v) => v.toFixed(1));
    const svg = svgEl('svg', { x, y: 22, width: 485, height: 400, viewBox: box.join(' '),
      preserveAspectRatio: 'xMidYMid meet', class: 'view' }, g);
    const parts = { cube: svgEl('rect', { class: 'cube' }, svg),
      ghost: svgEl('path', { class: 'ghost', d: '' }, svg), links: {} };
    for (const group of LINK_GROUPS) {
      parts.links[group] = svgEl('path', { class: 'link-' + group, d: '' }, svg);
    }
    parts.nacelle = svgEl('circle', { class: 'nacelle', r: 10, cx: 0, cy: 0 }, svg);
    parts.target = svgEl('path', { class: 'target', d: '' }, svg);
    robotViews[name] = parts;
  });
}

function pathOf(rows, [i, j]) {  // rows [x1, y1, z1, x2, y2, z2] (m) -> 'M u v L u v ...' (mm)
  let d = '';
  for (const r of rows) {
    d += `M${(r[i] * MM).toFixed(1)} ${(-r[j] * MM).toFixed(1)}`
      + `L${(r[3 + i] * MM).toFixed(1)} ${(-r[3 + j] * MM).toFixed(1)}`;
  }
  return d;
}

function drawRobot(robot, boxes) {
  if (!robotViews.top) buildRobotViews(boxes);
  for (const [name, axes] of Object.entries(VIEW_AXES)) {
    const parts = robotViews[name];
    const [i, j] = axes;
    const c = robot.cube.center;
    const h = robot.cube.half;
    setAttr(parts.cube, 'x', ((c[i] - h) * MM).toFixed(1));
    setAttr(parts.cube, 'y', (-(c[j] + h) * MM).toFixed(1));
    setAttr(parts.cube, 'width', (2 * h * MM).toFixed(1));
    setAttr(parts.cube, 'height', (2 * h * MM).toFixed(1));
    for (const group of LINK_GROUPS) {
      setAttr(parts.links[group], 'd', robot.robot ? pathOf(robot.robot[group], axes) : '');
    }
    setAttr(parts.ghost, 'd', robot.ghost
      ? LINK_GROUPS.map((group) => pathOf(robot.ghost[group], axes)).join('') : '');
    const n = robot.nacelle;
    setAttr(parts.nacelle, 'visibility', n ? 'visible' : 'hidden');
    if (n) {
      setAttr(parts.nacelle, 'cx', (n[i] * MM).toFixed(1));
      setAttr(parts.nacelle, 'cy', (-n[j] * MM).toFixed(1));
    }
    const t = robot.target;
    const u = t ? t[i] * MM : 0;
    const v = t ? -t[j] * MM : 0;
    setAttr(parts.target, 'd', t
      ? `M${(u - 15).toFixed(1)} ${(v - 15).toFixed(1)}L${(u + 15).toFixed(1)} ${(v + 15).toFixed(1)}`
        + `M${(u - 15).toFixed(1)} ${(v + 15).toFixed(1)}L${(u + 15).toFixed(1)} ${(v - 15).toFixed(1)}`
      : '');
  }
  view.robotDraws += 1;
}

// --- orders ------------------------------------------------------------------------------
async function order(action, body) {
  let result;
  try {
    const response = await fetch('/api/' + action, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body || {}),
    });
    result = await response.json();
  } catch (err) {
    result = { ok: false, message: `the panel did not answer: ${err}` };
  }
  say(result.message, result.ok);
  return result;
}

function say(text, ok) {
  view.messages.push({ text, ok });
  const last = $('last-message');
  last.textContent = text;
  last.className = 'message ' + (ok ? 'good' : 'bad');
  const li = document.createElement('li');
  li.textContent = `${new Date().toLocaleTimeString()}  ${text}`;
  li.className = ok ? 'good' : 'bad';
  const log = $('log');
  log.prepend(li);
  while (log.children.length > 50) log.lastChild.remove();
}

function bind() {
  $('btn-enable').addEventListener('click', () => order('enable', { on: true }));
  $('btn-disable').addEventListener('click', () => order('enable', { on: false }));
  $('btn-stop').addEventListener('click', () => order('stop'));
  $('btn-pause').addEventListener('click', () => order('pause'));
  $('btn-resume').addEventListener('click', () => order('resume'));
  $('speed-scale').addEventListener('input',
    () => setText('speed-value', `${$('speed-scale').value} %`));
  $('speed-scale').addEventListener('change', () => order('param',
    { name: 'speed_scaling', value: String(Number($('speed-scale').value) / 100) }));
  $('btn-typical').addEventListener('click', () => order('typical'));
  $('btn-cycle').addEventListener('click', async () => {
    const reply = await order('cycle', { count: Number($('cycle-count').value) });
    if (reply && reply.ok) {
      setText('cycle-time', `cycle ${(reply.cycle_time * 1000).toFixed(0)} ms (mean of ${reply.cycles})`);
    }
  });
  $('btn-mode').addEventListener('click',
    () => order('param', { name: 'control_mode', value: $('mode-select').value }));
  $('btn-record-start').addEventListener('click', () =>
    order('record', { action: 'start', name: $('record-name').value }));
  $('btn-record-stop').addEventListener('click', () => order('record', { action: 'stop' }));
  const labels = {
    cartesian: ['x mm', 'y mm', 'z mm', 'θ deg'], joint: ['q1 deg', 'q2 deg', 'q3 deg', 'q4 deg'],
  };
  $('move-space').addEventListener('change', () => {
    labels[$('move-space').value].forEach((text, i) => setText('lbl-' + 'abcd'[i], text));
  });
  $('move-fastest').addEventListener('change', () => {
    $('move-duration').disabled = $('move-fastest').checked;
  });
  $('move-form').addEventListener('submit', (event) => {
    event.preventDefault();
    const target = ['a', 'b', 'c', 'd'].map((k) => Number($('move-' + k).value));
    const duration = $('move-fastest').checked ? 0 : Number($('move-duration').value);
    const maxSpeed = Number($('move-max-speed').value) || 0;
    order('move', { space: $('move-space').value, target, duration, max_speed: maxSpeed });
  });
}

// --- the plot ----------------------------------------------------------------------------
// A sweep display, like a patient monitor: time runs left to right over the window and wraps;
// each frame draws only the new rows and clears a narrow band ahead of them. Redrawing the
// whole canvas every frame would cost the browser (without a GPU) a quarter of a CPU at 20 Hz;
// the whole plot is drawn again only when a scale changes or the time base jumps.
const SERIES = [
  { index: 1, scale: MM, unit: 'mm', title: 'position error', floor: 0.1, color: '#c0262d' },
  { index: 2, scale: DEG, unit: '°', title: 'θ error', floor: 0.05, color: '#7a3fc0' },
  { index: 3, scale: 1, unit: 'm/s', title: 'nacelle speed', floor: 0.1, color: '#2457c5' },
];
const LEFT = 64;  // px, labels
const GAP = 10;  // px cleared ahead of the newest row
const plot = { origin: null, top: [], bottom: [], right: 0, scale: [], last: null,
  drawnT: -Infinity, drawnAt: 0, lastX: LEFT, checkedAt: 0, full: 0, increments: 0 };
view.plot = plot;
let drawPending = false;

function requestDraw() {
  if (!drawPending) { drawPending = true; requestAnimationFrame(draw); }
}

function niceCeil(v) {  // 1, 2 or 5 x 10^k at or above v
  const k = Math.pow(10, Math.floor(Math.log10(v)));
  for (const m of [1, 2, 5, 10]) if (m * k >= v * 0.999) return m * k;
  return 10 * k;
}

function peaks() {
  return SERIES.map((s) => {
    let peak = s.floor;
    for (const r of view.rows) if (r[s.index] !== null) peak = Math.max(peak, r[s.index] * s.scale);
    return niceCeil(peak);
  });
}

function geometry(canvas) {
  const strip = canvas.height / SERIES.length;
  plot.top = SERIES.map((_, k) => k * strip + 18);
  plot.bottom = SERIES.map((_, k) => (k + 1) * strip - 16);
  plot.right = canvas.width - 10;
}

function sweepX(t) {
  const u = (((t - plot.origin) % view.window) + view.window) % view.window;
  return LEFT + (u / view.window) * (plot.right - LEFT);
}

function yOf(k, v) {
  return plot.bottom[k] - (Math.min(v, plot.scale[k]) / plot.scale[k]) * (plot.bottom[k] - plot.top[k]);
}

function clearBand(ctx, x0, x1) {  // clear [x0, x1) in every strip, wrapping at the right
  const parts = x1 <= plot.right ? [[x0, x1]] : [[x0, plot.right], [LEFT, LEFT + x1 - plot.right]];
  for (const [a, b] of parts) {
    if (b <= a) continue;
    SERIES.forEach((_, k) => ctx.clearRect(a, plot.top[k] - 1, b - a, plot.bottom[k] - plot.top[k] + 1));
  }
}

function drawFull(ctx, canvas) {
  plot.full += 1;
  geometry(canvas);
  plot.scale = peaks();
  plot.checkedAt = performance.now();
  const rows = view.rows;
  if (plot.origin === null && rows.length) plot.origin = rows[0][0];
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.font = '12px system-ui, sans-serif';
  SERIES.forEach((s, k) => {
    ctx.fillStyle = '#1c2330';
    ctx.fillText(`${s.title} (${s.unit})`, LEFT + 6, plot.top[k] - 5);
    ctx.fillStyle = '#6b7385';
    ctx.fillText(String(plot.scale[k]), 4, plot.top[k] + 10);
    ctx.fillText('0', 4, plot.bottom[k]);
    ctx.strokeStyle = '#d8dce4';
    ctx.beginPath();
    ctx.moveTo(LEFT - 1, plot.top[k]); ctx.lineTo(LEFT - 1, plot.bottom[k] + 1);
    ctx.lineTo(plot.right, plot.bottom[k] + 1);
    ctx.stroke();
  });
  ctx.fillStyle = '#6b7385';
  ctx.fillText(`sweep: last ${view.window.toFixed(0)} s`, plot.right - 90, canvas.height - 2);
  plot.last = null;
  if (!rows.length) return;
  drawRows(ctx, rows);
}

const BREAK_S = 0.1;  // s without rows: the trace breaks instead of bridging the gap
const QUIET_MS = 250;  // ms between drawings of traces that do not change

function quiet(rows) {  // no row moves a trace by half a pixel
  if (!plot.last) return false;
  return SERIES.every((s, k) => {
    const last = plot.last[k];
    return last !== null && rows.every((r) => r[s.index] !== null
      && Math.abs(yOf(k, r[s.index] * s.scale) - last[1]) < 0.5);
  });
}

function drawRows(ctx, rows) {  // continue the traces through ``rows`` (in time order)
  ctx.lineWidth = 1.5;
  const lasts = [];
  SERIES.forEach((s, k) => {
    ctx.strokeStyle = s.color;
    ctx.beginPath();
    let prev = plot.last ? plot.last[k] : null;
    if (prev) ctx.moveTo(prev[0], prev[1]);
    for (const r of rows) {
      const v = r[s.index];
      if (v === null) { prev = null; continue; }
      const x = sweepX(r[0]);
      const y = yOf(k, v * s.scale);
      if (prev && x >= prev[0] && r[0] - prev[2] < BREAK_S) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      prev = [x, y, r[0]];
    }
    ctx.stroke();
    lasts[k] = prev;
  });
  plot.last = lasts;
  plot.drawnT = rows[rows.length - 1][0];
  plot.lastX = sweepX(plot.drawnT);
  plot.drawnAt = performance.now();
  clearBand(ctx, plot.lastX + 2, plot.lastX + GAP);
  ctx.lineWidth = 1;
}

function fitCanvas(canvas) {  // one canvas pixel per screen pixel: no scaling when composited
  const ratio = window.devicePixelRatio || 1;
  const w = Math.round(canvas.clientWidth * ratio);
  const h = Math.round(canvas.clientHeight * ratio);
  if (w > 0 && h > 0 && (canvas.width !== w || canvas.height !== h)) {
    canvas.width = w;
    canvas.height = h;
    plot.scale = [];  // redraw it all
  }
}

function draw() {
  drawPending = false;
  view.draws += 1;
  const canvas = $('plot');
  fitCanvas(canvas);
  const ctx = canvas.getContext('2d');
  const rows = view.rows;
  const fresh = [];
  for (let i = rows.length - 1; i >= 0 && rows[i][0] > plot.drawnT; i -= 1) fresh.push(rows[i]);
  fresh.reverse();
  const jumped = fresh.length && (plot.origin === null || fresh[0][0] - plot.drawnT > view.window);
  let rescale = !plot.scale.length || jumped;
  for (const r of fresh) {
    SERIES.forEach((s, k) => { if (r[s.index] !== null && r[s.index] * s.scale > plot.scale[k]) rescale = true; });
  }
  if (!rescale && performance.now() - plot.checkedAt > 1000) {  // a peak left the window?
    plot.checkedAt = performance.now();
    rescale = peaks().some((p, k) => p < plot.scale[k]);
  }
  if (rescale) { drawFull(ctx, canvas); return; }
  if (!fresh.length) return;
  // Flat traces of a robot at rest are drawn a few times a second: each drawing costs the
  // browser a whole render, and nothing would be seen in between.
  if (!(view.state && view.state.mode === 'MOVING') && quiet(fresh)
      && performance.now() - plot.drawnAt < QUIET_MS) return;
  plot.increments += 1;
  const x0 = plot.lastX;
  const x1 = sweepX(fresh[fresh.length - 1][0]);
  clearBand(ctx, x0 + 1, (x1 >= x0 ? x1 : plot.right + (x1 - LEFT)) + GAP);
  drawRows(ctx, fresh);
}

// --- connection --------------------------------------------------------------------------
function connect() {
  if (window.EventSource && !location.search.includes('poll')) {
    const stream = new EventSource('/api/stream');
    stream.onmessage = (event) => apply(JSON.parse(event.data));
    return;
  }
  const poll = async () => {  // one frame per 50 ms where EventSource is missing
    try {
      const response = await fetch(`/api/state?cursor=${view.cursor}&params=${view.paramsVersion}`);
      apply(await response.json());
    } catch (err) { /* the watchdog says so */ }
    setTimeout(poll, 50);
  };
  poll();
}

function watchdog() {
  const age = performance.now() - view.lastFrameAt;
  if (view.frames && age > STALE_MS) {
    setText('controller-status', `the panel does not answer (no update for ${(age / 1000).toFixed(1)} s)`);
    setClass($('controller-status'), 'status gone');
  }
}

let rateFrames = 0;
function frameRate() {
  setText('frame-rate', `${view.frames - rateFrames} updates/s`);
  rateFrames = view.frames;
}

bind();
connect();
setInterval(watchdog, 250);
setInterval(frameRate, 1000);
window.addEventListener('resize', requestDraw);
draw();
