// The zenarm pendant: draws the views the server streams (/api/stream, server-sent
// events) and turns the buttons into POSTs (/api/cmd/<verb>, /api/jog, /api/estop,
// /api/io, /api/enable, /api/program). No libraries: the 3-D view is a perspective
// projection on a 2-D canvas, the arm's links and joints drawn as shaded cylinders.
'use strict';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
let robot = params.get('robot'); // null: the server's robot
let source = null;
let view = null;
let trail = []; // TCP positions (mm)
let samples = []; // { t (s), q (deg) }: the joint plot's
const state = {
  views: 0, drawnLinks: 0, lastReply: null, estopAt: null, estopShownMs: null,
  enabling: false, programLine: 0, programState: null, problems: [], enableRefreshMs: 150,
};
window.zenarmPendant = state; // for tests and the curious

function withRobot(path) {
  if (!robot) return path;
  return path + (path.includes('?') ? '&' : '?') + 'robot=' + encodeURIComponent(robot);
}

// ---- the view stream -------------------------------------------------------------

function connect() {
  if (source) source.close();
  source = new EventSource(withRobot('/api/stream'));
  source.addEventListener('view', (e) => {
    let v;
    try { v = JSON.parse(e.data); } catch { return; }
    onView(v);
  });
  source.onerror = () => { setLink(false, 'pendant server unreachable'); enableRelease(); jogStop(); };
}

function setLink(on, text) {
  const l = $('link');
  l.className = 'badge ' + (on ? 'on' : 'off');
  l.textContent = text;
}

function onView(v) {
  state.views += 1;
  if (!v.live || !v.joints_deg) {
    setLink(false, v.robot ? `no state from ${v.robot}` : 'no state');
    if (view) { view.live = false; }
    $('safety').className = 'safety stopped';
    $('safety').textContent = `No state from the controller of "${v.robot}" for ${v.age_ms !== undefined ? (v.age_ms / 1000).toFixed(1) + ' s' : 'a while'}: is it running?`;
    return;
  }
  view = v;
  state.tcpAxes = v.tcp_axes;
  setLink(true, `live: ${v.robot}`);
  // How long the page took to show a stop after its own e-stop was pressed (ms).
  if (state.estopAt !== null && (v.safety.level === 'stopping' || v.safety.level === 'stopped')) {
    state.estopShownMs = performance.now() - state.estopAt;
    state.estopAt = null;
  }
  const last = trail[trail.length - 1];
  const p = v.tcp_mm;
  if (p.every(Number.isFinite) && (!last || Math.hypot(p[0] - last[0], p[1] - last[1], p[2] - last[2]) > 0.5)) {
    trail.push(p);
    if (trail.length > 3000) trail.shift();
  }
  const t = v.time_ns / 1e9;
  if (samples.length && t < samples[samples.length - 1].t) samples = []; // a new recording or restart
  samples.push({ t, q: v.joints_deg });
  while (samples.length && samples[0].t < t - 10) samples.shift();
  readouts(v);
  programView(v.program);
  drawArm();
  drawPlot();
}

const fmt = (x, d = 1) => (Number.isFinite(x) ? x.toFixed(d) : '–');

function readouts(v) {
  $('holder').textContent = v.holder || 'nobody';
  $('group').textContent = v.group;
  $('mode').textContent = v.mode.toUpperCase();
  $('power').textContent = v.powered ? 'on' : 'off';
  $('homed').textContent = v.homed ? 'yes' : 'no';
  const i = v.inputs || {};
  const words = [
    i.estop_pressed ? 'E-STOP PRESSED' : 'e-stop released',
    'enabling ' + (i.enabling || '?'),
    i.door_closed ? 'door closed' : 'DOOR OPEN',
    i.light_curtain_clear ? 'curtain clear' : 'CURTAIN INTERRUPTED',
  ];
  $('inputs').textContent = words.join(', ');
  $('ik').textContent = v.ik_rtt_us ? `last batch ${(v.ik_rtt_us / 1000).toFixed(2)} ms` : '–';
  const s = $('safety');
  s.className = 'safety ' + v.safety.level;
  s.textContent = v.safety.text;
  const rows = v.joints_deg.map((q, j) => {
    const [lo, hi] = v.limits_deg[j] || [-180, 180];
    const f = Math.max(0, Math.min(1, (q - lo) / (hi - lo)));
    const near = Math.min(q - lo, hi - q) < 0.05 * (hi - lo);
    const bar = `<div class="limit${near ? ' near' : ''}" data-joint="${j}" data-fraction="${f.toFixed(4)}" title="${fmt(lo, 1)}° … ${fmt(hi, 1)}°"><i style="left:${(f * 100).toFixed(2)}%"></i></div>`;
    return `<tr><th>J${j + 1}</th><td>${fmt(q, 2)}</td><td>${bar}</td><td>${fmt(v.velocities_deg_s[j], 1)}</td><td>${fmt(v.following_error_deg[j], 3)}</td></tr>`;
  });
  $('joints').innerHTML = rows.join('');
  $('config').textContent = v.configuration || '–';
  $('tcp').textContent = v.tcp_mm.map((x) => fmt(x, 1)).join('  ');
  $('rpy').textContent = v.tcp_rpy_deg.map((x) => fmt(x, 1)).join('  ');
  $('speed').textContent = fmt(v.tcp_speed_mm_s, 1) + ' mm/s';
  $('power-on').classList.toggle('active', v.powered);
  $('power-off').classList.toggle('active', !v.powered);
  $('mode-t1').classList.toggle('active', v.mode === 't1');
  $('mode-auto').classList.toggle('active', v.mode === 'auto');
  $('enable-state').textContent = (state.enabling ? 'held here' : 'not held here') + ` — the controller sees it ${i.enabling || '?'}`;
  $('io-door').checked = !!i.door_closed;
  $('io-curtain').checked = !!i.light_curtain_clear;
  $('trail-len').textContent = trail.length;
}

// ---- the 3-D view ----------------------------------------------------------------

const cam = { az: -0.9, el: 0.45, zoom: 1.0 };
const resetCam = () => Object.assign(cam, { az: -0.9, el: 0.45, zoom: 1.0 });

// World (mm, z up) to canvas pixels: turn about z by az, tilt by el, perspective.
function project(p, c) {
  const ca = Math.cos(cam.az), sa = Math.sin(cam.az), ce = Math.cos(cam.el), se = Math.sin(cam.el);
  const x = ca * p[0] - sa * p[1];
  const y = sa * p[0] + ca * p[1];
  const z = p[2] - 300;
  const depth = y * ce - z * se;
  const up = y * se + z * ce;
  const d = 2600;
  const s = (d / (d + depth)) * cam.zoom * c.height / 1100;
  return [c.width / 2 + x * s, c.height / 2 - up * s, depth];
}

function line(g, c, a, b, color, width) {
  const p = project(a, c), q = project(b, c);
  g.strokeStyle = color;
  g.lineWidth = width;
  g.beginPath();
  g.moveTo(p[0], p[1]);
  g.lineTo(q[0], q[1]);
  g.stroke();
}

// A shaded solid: polygons (world mm) with a colour, drawn far to near (painter's order).
const LIGHT = (() => { const l = [-0.4, -0.5, 0.77]; const n = Math.hypot(...l); return l.map((x) => x / n); })();
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const mul = (a, k) => [a[0] * k, a[1] * k, a[2] * k];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const unit = (a) => { const n = Math.hypot(...a); return n > 1e-12 ? mul(a, 1 / n) : [0, 0, 1]; };
function shade(rgb, normal) {
  const k = 0.38 + 0.62 * Math.max(0, dot(unit(normal), LIGHT));
  return `rgb(${Math.round(rgb[0] * k)},${Math.round(rgb[1] * k)},${Math.round(rgb[2] * k)})`;
}
// A cylinder from a to b of radius r as side quads and two caps.
function cylinder(polys, a, b, r, rgb, n = 14) {
  const w = unit(sub(b, a));
  const u = unit(cross(w, Math.abs(w[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0]));
  const v = cross(w, u);
  const ring = (c) => Array.from({ length: n }, (_, k) => {
    const t = (2 * Math.PI * k) / n;
    return add(c, add(mul(u, r * Math.cos(t)), mul(v, r * Math.sin(t))));
  });
  const ra = ring(a), rb = ring(b);
  for (let k = 0; k < n; k++) {
    const k1 = (k + 1) % n;
    const t = (2 * Math.PI * (k + 0.5)) / n;
    polys.push({ pts: [ra[k], ra[k1], rb[k1], rb[k]], fill: shade(rgb, add(mul(u, Math.cos(t)), mul(v, Math.sin(t)))) });
  }
  polys.push({ pts: ra, fill: shade(rgb, mul(w, -1)) });
  polys.push({ pts: rb, fill: shade(rgb, w) });
}
// An axis-aligned box between corners lo and hi.
function box(polys, lo, hi, rgb) {
  const P = (x, y, z) => [x ? hi[0] : lo[0], y ? hi[1] : lo[1], z ? hi[2] : lo[2]];
  const faces = [
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, -1]], [[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1], [0, 0, 1]],
    [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1], [0, -1, 0]], [[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1], [0, 1, 0]],
    [[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [-1, 0, 0]], [[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1], [1, 0, 0]],
  ];
  for (const f of faces) polys.push({ pts: f.slice(0, 4).map((c) => P(...c)), fill: shade(rgb, f[4]) });
}
function paint(g, c, polys) {
  const pr = polys.map((p) => {
    const q = p.pts.map((x) => project(x, c));
    return { q, depth: q.reduce((s, x) => s + x[2], 0) / q.length, fill: p.fill };
  });
  pr.sort((a, b) => b.depth - a.depth);
  for (const p of pr) {
    g.fillStyle = p.fill;
    g.beginPath();
    p.q.forEach((x, i) => (i === 0 ? g.moveTo(x[0], x[1]) : g.lineTo(x[0], x[1])));
    g.closePath();
    g.fill();
  }
}

const ARM_RGB = [0xf0, 0xb4, 0x29];
const DIM_RGB = [0x7d, 0x6a, 0x3a];
const JOINT_RGB = [0x9a, 0xa6, 0xb4];

function drawArm() {
  const c = $('arm'), g = c.getContext('2d');
  g.fillStyle = '#0b0f14';
  g.fillRect(0, 0, c.width, c.height);
  g.lineCap = 'round';
  // Floor grid, 1.6 m square, every 100 mm, and the world axes.
  for (let k = -800; k <= 800; k += 100) {
    line(g, c, [k, -800, 0], [k, 800, 0], k === 0 ? '#3a4656' : '#1f2833', 1);
    line(g, c, [-800, k, 0], [800, k, 0], k === 0 ? '#3a4656' : '#1f2833', 1);
  }
  line(g, c, [0, 0, 0], [200, 0, 0], '#e05050', 2);
  line(g, c, [0, 0, 0], [0, 200, 0], '#50c050', 2);
  line(g, c, [0, 0, 0], [0, 0, 200], '#5080ff', 2);
  if (!view) return;
  // The workspace cuboid, when the controller has one.
  if (view.workspace_mm) {
    const [lo, hi] = view.workspace_mm;
    const P = (x, y, z) => [x ? hi[0] : lo[0], y ? hi[1] : lo[1], z ? hi[2] : lo[2]];
    for (const [a, b] of [[[0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]], [[0, 0, 1], [1, 0, 1]], [[0, 1, 1], [1, 1, 1]],
      [[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]], [[0, 0, 1], [0, 1, 1]], [[1, 0, 1], [1, 1, 1]],
      [[0, 0, 0], [0, 0, 1]], [[1, 0, 0], [1, 0, 1]], [[0, 1, 0], [0, 1, 1]], [[1, 1, 0], [1, 1, 1]]]) {
      line(g, c, P(...a), P(...b), '#3fa7d6', 1.2);
    }
  }
  // The arm: a pedestal box, each link a cylinder between its frames' origins, each joint
  // a housing along its axis, the tool a thin cylinder from the flange to the TCP.
  const pts = view.links_mm;
  const rgb = view.live ? ARM_RGB : DIM_RGB;
  const r = view.link_radius_mm || 35;
  const polys = [];
  const b0 = pts[0];
  box(polys, [b0[0] - 2.2 * r, b0[1] - 2.2 * r, Math.min(0, b0[2])], [b0[0] + 2.2 * r, b0[1] + 2.2 * r, b0[2] + 0.8 * r], JOINT_RGB);
  let drawn = 0;
  const last = pts.length - 1; // the TCP
  for (let i = 0; i + 1 < last; i++) {
    if (Math.hypot(...sub(pts[i + 1], pts[i])) > 1) cylinder(polys, pts[i], pts[i + 1], r * (i < 3 ? 1 : 0.75), rgb);
    drawn += 1;
  }
  (view.joint_axes || []).forEach((w, k) => {
    const p = pts[Math.min(k, last - 1)];
    const h = 1.2 * r * (k < 3 ? 1 : 0.8);
    cylinder(polys, sub(p, mul(w, h)), add(p, mul(w, h)), r * (k < 3 ? 1.2 : 0.9), JOINT_RGB);
  });
  const f = view.flange_mm;
  if (f && f.every(Number.isFinite) && Math.hypot(...sub(pts[last], f)) > 1) {
    cylinder(polys, f, pts[last], 0.35 * r, [0xd0, 0xd6, 0xde], 10);
  }
  drawn += 1; // the last link to the TCP (the flange and tool)
  paint(g, c, polys);
  // The TCP trail, over the arm.
  if (trail.length > 1) {
    g.strokeStyle = '#ff4fd8';
    g.lineWidth = 2.5;
    g.beginPath();
    trail.forEach((p, i) => {
      const q = project(p, c);
      if (i === 0) g.moveTo(q[0], q[1]); else g.lineTo(q[0], q[1]);
    });
    g.stroke();
  }
  // The tool frame at the TCP: x, y, z, 80 mm.
  const t = view.tcp_mm;
  if (t.every(Number.isFinite)) {
    ['#ff5050', '#50e050', '#5a8cff'].forEach((col, k) => {
      const a = view.tcp_axes[k];
      line(g, c, t, [t[0] + 80 * a[0], t[1] + 80 * a[1], t[2] + 80 * a[2]], col, 2.5);
    });
  }
  state.drawnLinks = drawn;
  c.dataset.links = String(drawn);
}

let drag = null;
function setupCamera() {
  const c = $('arm');
  c.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; c.setPointerCapture(e.pointerId); });
  c.addEventListener('pointermove', (e) => {
    if (!drag) return;
    cam.az += (e.clientX - drag[0]) * 0.01;
    cam.el = Math.max(-0.2, Math.min(1.5, cam.el + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    drawArm();
  });
  c.addEventListener('pointerup', () => { drag = null; });
  c.addEventListener('wheel', (e) => {
    e.preventDefault();
    cam.zoom = Math.max(0.3, Math.min(5, cam.zoom * (e.deltaY < 0 ? 1.1 : 1 / 1.1)));
    drawArm();
  }, { passive: false });
  c.addEventListener('dblclick', () => { resetCam(); drawArm(); });
}

// ---- the joint plot --------------------------------------------------------------

const COLORS = ['#ff6b6b', '#ffd93d', '#6bcB77', '#4d96ff', '#c77dff', '#ff9f1c'];

function drawPlot() {
  const c = $('plot'), g = c.getContext('2d');
  const W = c.width, H = c.height, L = 44, R = 70;
  g.fillStyle = '#0b0f14';
  g.fillRect(0, 0, W, H);
  g.font = '11px system-ui, sans-serif';
  const yOf = (deg) => H / 2 - (deg / 200) * (H / 2 - 8);
  for (const d of [-180, -90, 0, 90, 180]) {
    g.strokeStyle = d === 0 ? '#3a4656' : '#1f2833';
    g.lineWidth = 1;
    g.beginPath(); g.moveTo(L, yOf(d)); g.lineTo(W - R, yOf(d)); g.stroke();
    g.fillStyle = '#8b97a5';
    g.fillText(String(d), 6, yOf(d) + 4);
  }
  if (samples.length < 2) return;
  const tEnd = samples[samples.length - 1].t;
  const xOf = (t) => L + (W - L - R) * (1 - (tEnd - t) / 10);
  for (let j = 0; j < 6; j++) {
    g.strokeStyle = COLORS[j];
    g.lineWidth = 1.5;
    g.beginPath();
    samples.forEach((h, i) => {
      const x = xOf(h.t), y = yOf(h.q[j]);
      if (i === 0) g.moveTo(x, y); else g.lineTo(x, y);
    });
    g.stroke();
    g.fillStyle = COLORS[j];
    g.fillText(`J${j + 1} ${fmt(samples[samples.length - 1].q[j], 1)}°`, W - R + 6, 16 + j * 16);
  }
}

// ---- commands --------------------------------------------------------------------

function say(reply, kind) {
  state.lastReply = reply;
  const m = $('message');
  m.className = 'message ' + (kind || (reply.ok ? 'ok' : 'err'));
  m.textContent = reply.message;
}

async function post(path, body, quiet) {
  let reply;
  try {
    const r = await fetch(withRobot(path), {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body || {}),
    });
    try { reply = await r.json(); } catch { reply = { ok: false, message: `HTTP ${r.status}` }; }
  } catch (e) {
    reply = { ok: false, message: 'the pendant server did not answer: ' + e };
  }
  if (!quiet || !reply.ok) say(reply);
  return reply;
}

// A move the operator did not just command asks first (an in-page dialog).
function confirmMove(text) {
  return new Promise((resolve) => {
    const d = $('confirm');
    $('confirm-text').textContent = text;
    const done = (yes) => { d.close(); $('confirm-yes').onclick = null; $('confirm-no').onclick = null; resolve(yes); };
    $('confirm-yes').onclick = () => done(true);
    $('confirm-no').onclick = () => done(false);
    d.oncancel = () => done(false);
    d.showModal();
  });
}

async function home() {
  if (view && view.homed) {
    const yes = await confirmMove('The arm is already homed. Home drives every axis to its reference position now — move the arm?');
    if (!yes) { say({ ok: true, message: 'home: not moved' }); return; }
  }
  post('/api/cmd/home');
}

function setupButtons() {
  const on = (id, f) => $(id).addEventListener('click', f);
  on('power-on', () => post('/api/cmd/power', { on: true }));
  on('power-off', () => post('/api/cmd/power', { on: false }));
  on('home', home);
  on('reset', () => post('/api/cmd/reset'));
  on('mode-t1', () => post('/api/cmd/mode', { mode: 't1' }));
  on('mode-auto', () => post('/api/cmd/mode', { mode: 'auto' }));
  on('stop', () => post('/api/cmd/stop'));
  on('release', () => post('/api/release'));
  // The emergency stop acts on press, not on release of the mouse button; its answer is
  // shown as the stop it is, not as a success.
  const estop = async () => {
    state.estopAt = performance.now();
    jogStop();
    const r = await post('/api/estop', { pressed: true }, true);
    say(r, 'stop');
  };
  $('estop').addEventListener('pointerdown', estop);
  $('estop').addEventListener('keydown', (e) => { if (e.key === ' ' || e.key === 'Enter') estop(); });
  on('estop-release', () => post('/api/estop', { pressed: false }));
  on('trail-clear', () => { trail = []; drawArm(); });
  $('io-door').addEventListener('change', (e) => post('/api/io', { door_closed: e.target.checked }));
  $('io-curtain').addEventListener('change', (e) => post('/api/io', { light_curtain_clear: e.target.checked }));
  $('robot').addEventListener('change', (e) => {
    enableRelease();
    robot = e.target.value;
    const u = new URL(location.href);
    u.searchParams.set('robot', robot);
    window.history.replaceState(null, '', u);
    trail = []; samples = []; view = null;
    connect();
  });
}

// ---- the enabling device: a deliberate hold ---------------------------------------
// Held while the button is pressed (or Shift is down); repeated so that the server lets
// go when the page stops (closed, frozen, disconnected); released on pointer up, on
// leaving the window and on a lost connection.
let enableTimer = null;
function enableHold() {
  if (enableTimer !== null) return;
  state.enabling = true;
  $('enable').classList.add('held');
  $('enable').textContent = 'ENABLED — keep holding';
  const send = () => post('/api/enable', { held: true }, true);
  send();
  enableTimer = setInterval(send, state.enableRefreshMs);
}
function enableRelease() {
  if (enableTimer === null) return;
  clearInterval(enableTimer);
  enableTimer = null;
  state.enabling = false;
  $('enable').classList.remove('held');
  $('enable').textContent = 'hold to enable';
  post('/api/enable', { held: false }, true);
}
function setupEnable() {
  const b = $('enable');
  b.addEventListener('pointerdown', (e) => { b.setPointerCapture(e.pointerId); enableHold(); });
  for (const ev of ['pointerup', 'pointercancel', 'lostpointercapture']) b.addEventListener(ev, enableRelease);
  document.addEventListener('keydown', (e) => { if (e.key === 'Shift' && !e.repeat) enableHold(); });
  document.addEventListener('keyup', (e) => { if (e.key === 'Shift') enableRelease(); });
  window.addEventListener('blur', enableRelease);
  document.addEventListener('visibilitychange', () => { if (document.hidden) enableRelease(); });
}

// ---- jogging ----------------------------------------------------------------------
// While a jog button is held, a jog every 50 ms (the controller ends the jog 100 ms after
// the last one); on release, zeros. The override scales 250 mm/s, 45 °/s (Cartesian) and
// 45 °/s (joints).
let jogTimer = null;
let jogBusy = false;
const override = () => Number($('jog-override').value) / 100;
function frame() { return document.querySelector('input[name=jog-frame]:checked').value; }
function jogBody(spec) {
  const k = override();
  if (spec.joint !== undefined) {
    const q = [0, 0, 0, 0, 0, 0];
    q[spec.joint] = spec.sign * 45 * k;
    return { joints_deg_s: q };
  }
  const lin = [0, 0, 0], ang = [0, 0, 0];
  const axis = spec.axis;
  const i = { x: 0, y: 1, z: 2 }[axis.replace(/^r/, '')[0]];
  if (axis.startsWith('r')) ang[i] = spec.sign * 45 * k; else lin[i] = spec.sign * 250 * k;
  return { linear_mm_s: lin, angular_deg_s: ang, frame: frame() };
}
function jogStart(spec, button) {
  jogStop();
  button.classList.add('active');
  const body = jogBody(spec);
  const send = async () => {
    if (jogBusy) return;
    jogBusy = true;
    const r = await post('/api/jog', body, true);
    jogBusy = false;
    if (!r.ok) jogStop();
  };
  send();
  jogTimer = setInterval(send, 50);
}
function jogStop() {
  if (jogTimer === null) return;
  clearInterval(jogTimer);
  jogTimer = null;
  document.querySelectorAll('[data-jog], [data-jjog]').forEach((b) => b.classList.remove('active'));
  post('/api/jog', { linear_mm_s: [0, 0, 0], angular_deg_s: [0, 0, 0] }, true);
}
function speedText() {
  const k = override();
  $('jog-override-text').textContent = `${Math.round(k * 100)} %`;
  $('jog-speed-text').textContent = frame() === 'joints'
    ? `${(45 * k).toFixed(1)} °/s per joint`
    : `${(250 * k).toFixed(0)} mm/s · ${(45 * k).toFixed(1)} °/s (${frame()} frame)`;
}
function setupJog() {
  const hold = (b, spec) => {
    b.addEventListener('pointerdown', (e) => { b.setPointerCapture(e.pointerId); jogStart(spec, b); });
    for (const ev of ['pointerup', 'pointercancel', 'lostpointercapture']) b.addEventListener(ev, jogStop);
  };
  document.querySelectorAll('[data-jog]').forEach((b) => {
    const a = b.dataset.jog;
    hold(b, { axis: a.slice(0, -1), sign: a.endsWith('+') ? 1 : -1 });
  });
  document.querySelectorAll('[data-jjog]').forEach((b) => {
    const a = b.dataset.jjog;
    hold(b, { joint: Number(a.slice(0, -1)), sign: a.endsWith('+') ? 1 : -1 });
  });
  document.querySelectorAll('input[name=jog-frame]').forEach((r) => r.addEventListener('change', () => {
    jogStop();
    $('jog-joints').hidden = frame() !== 'joints';
    $('jog-cart').hidden = frame() === 'joints';
    speedText();
  }));
  $('jog-override').addEventListener('input', speedText);
  speedText();
  window.addEventListener('blur', jogStop);
  document.addEventListener('visibilitychange', () => { if (document.hidden) jogStop(); });
}

// ---- the program view ---------------------------------------------------------------
let lines = [];
let runId = null;
function listing(text) {
  lines = text.split('\n');
  $('prog-lines').innerHTML = lines.map((l, i) => `<li data-line="${i + 1}"></li>`).join('');
  [...$('prog-lines').children].forEach((li, i) => { li.textContent = lines[i] || ' '; });
  markLine(0);
}
function markLine(n) {
  const ol = $('prog-lines');
  const old = ol.querySelector('li.current');
  if (old) old.classList.remove('current');
  const li = ol.querySelector(`li[data-line="${n}"]`);
  if (li) {
    li.classList.add('current');
    li.scrollIntoView({ block: 'nearest' });
  }
}
function showProblems(problems) {
  state.problems = problems || [];
  const ul = $('prog-problems');
  ul.innerHTML = '';
  $('prog-lines').querySelectorAll('li.problem').forEach((li) => li.classList.remove('problem'));
  for (const p of state.problems) {
    const li = document.createElement('li');
    li.dataset.line = p.line;
    li.textContent = `line ${p.line}, column ${p.col}: ${p.kind}: ${p.message}` +
      (p.knock_on_of ? ` (may only follow from line ${p.knock_on_of})` : '');
    if (p.knock_on_of) li.className = 'knock';
    li.addEventListener('click', () => markLine(p.line));
    ul.appendChild(li);
    const row = $('prog-lines').querySelector(`li[data-line="${p.line}"]`);
    if (row) row.classList.add('problem');
  }
}
async function programs() {
  try {
    const r = await (await fetch('/api/programs')).json();
    $('prog-dir').textContent = r.dir + '/';
    $('prog-list').innerHTML = r.programs.length
      ? r.programs.map((n) => `<option value="${n}">${n}</option>`).join('')
      : '<option value="">(none here: paste one)</option>';
  } catch { /* the stream's error says it */ }
}
async function loadProgram() {
  const name = $('prog-list').value;
  if (!name) return;
  const r = await fetch('/api/program?name=' + encodeURIComponent(name));
  const j = await r.json();
  if (!r.ok) { say({ ok: false, message: j.message }); return; }
  $('prog-text').value = j.text;
  $('prog-name').value = j.name;
  listing(j.text);
  showProblems([]);
  $('prog-status').textContent = `${j.name}: loaded (${lines.length} lines)`;
}
async function sendProgram(checkOnly) {
  const text = $('prog-text').value;
  listing(text);
  const name = $('prog-name').value.trim() || 'pasted.ngc';
  const r = await post('/api/program', { name, text, check_only: checkOnly }, true);
  showProblems(r.problems);
  const st = $('prog-status');
  st.className = 'message ' + (r.ok ? 'ok' : 'err');
  st.textContent = r.ok
    ? (checkOnly ? `${name}: the check passed — ${r.segments} segments, ${fmt(r.length_mm, 1)} mm, ${fmt(r.duration_s, 2)} s` : r.message)
    : `${name}: ${r.problems && r.problems.length ? r.problems.length + ' problem(s); nothing moved' : r.message}`;
  if (r.ok && !checkOnly) runId = r.id;
}
function programView(p) {
  if (!p) return;
  const mine = runId === null || p.id === runId;
  if (!mine) return;
  state.programState = p.state;
  $('prog-progress').value = p.total_s > 0 ? p.elapsed_s / p.total_s : 0;
  if (runId !== null) {
    const st = $('prog-status');
    st.className = 'message' + (p.state === 'stopped' ? ' err' : '');
    st.textContent = `${p.name}: ${p.state} — line ${p.line}, segment ${p.segment}/${p.segments}, ${fmt(p.elapsed_s, 1)} of ${fmt(p.total_s, 1)} s, path deviation ${fmt(p.max_path_dev_mm, 3)} mm` +
      (p.cause ? ` (${p.cause})` : '');
    if (p.line !== state.programLine) { state.programLine = p.line; markLine(p.line); }
  }
}
function setupProgram() {
  $('prog-load').addEventListener('click', loadProgram);
  $('prog-check').addEventListener('click', () => sendProgram(true));
  $('prog-run').addEventListener('click', () => sendProgram(false));
  $('prog-pause').addEventListener('click', () => post('/api/cmd/pause'));
  $('prog-resume').addEventListener('click', () => post('/api/cmd/resume'));
  $('prog-abort').addEventListener('click', () => post('/api/cmd/abort'));
  $('prog-text').addEventListener('change', () => listing($('prog-text').value));
}

// The robots seen (a replay shows as "replay").
async function robots() {
  try {
    const r = await (await fetch('/api/robots')).json();
    if (!robot) robot = r.default;
    if (r.enable_refresh_ms) state.enableRefreshMs = r.enable_refresh_ms;
    const sel = $('robot');
    const names = r.robots.includes(robot) ? r.robots : r.robots.concat([robot]);
    if (sel.options.length !== names.length || [...sel.options].some((o, i) => o.value !== names[i])) {
      sel.innerHTML = names.map((n) => `<option value="${n}">${n}</option>`).join('');
    }
    sel.value = robot;
  } catch { /* the stream's error says it */ }
}

setupCamera();
setupButtons();
setupEnable();
setupJog();
setupProgram();
drawArm();
drawPlot();
programs();
robots().then(connect);
setInterval(robots, 2000);
