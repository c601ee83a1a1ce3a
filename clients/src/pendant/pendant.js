// The zenarm pendant: draws the views the server streams (/api/stream, server-sent
// events) and turns the buttons into POSTs (/api/cmd/<verb>, /api/jog, /api/estop,
// /api/io). No libraries: the 3-D view is a perspective projection on a 2-D canvas.
'use strict';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
let robot = params.get('robot'); // null: the server's robot
let source = null;
let view = null;
let trail = []; // TCP positions (mm)
let samples = []; // { t (s), q (deg) }: the joint plot's
const state = { views: 0, drawnLinks: 0, lastReply: null, estopAt: null, estopShownMs: null };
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
  source.onerror = () => setLink(false, 'pendant server unreachable');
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
  const rows = v.joints_deg.map((q, j) =>
    `<tr><th>J${j + 1}</th><td>${fmt(q, 2)}</td><td>${fmt(v.velocities_deg_s[j], 2)}</td><td>${fmt(v.following_error_deg[j], 3)}</td></tr>`);
  $('joints').innerHTML = rows.join('');
  $('tcp').textContent = v.tcp_mm.map((x) => fmt(x, 1)).join('  ');
  $('rpy').textContent = v.tcp_rpy_deg.map((x) => fmt(x, 1)).join('  ');
  $('speed').textContent = fmt(v.tcp_speed_mm_s, 1) + ' mm/s';
  $('power-on').classList.toggle('active', v.powered);
  $('power-off').classList.toggle('active', !v.powered);
  $('mode-t1').classList.toggle('active', v.mode === 't1');
  $('mode-auto').classList.toggle('active', v.mode === 'auto');
  if (document.activeElement !== $('io-enabling')) $('io-enabling').value = i.enabling || 'enabled';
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
  // The arm: the links as thick segments, joints as discs.
  const pts = view.links_mm;
  const color = view.live ? '#f0b429' : '#7d6a3a';
  let drawn = 0;
  for (let i = 0; i + 1 < pts.length; i++) {
    line(g, c, pts[i], pts[i + 1], '#000000', 15);
    line(g, c, pts[i], pts[i + 1], color, 11);
    drawn += 1;
  }
  for (const p of pts) {
    const q = project(p, c);
    g.fillStyle = '#e8edf2';
    g.beginPath();
    g.arc(q[0], q[1], 4.5, 0, 2 * Math.PI);
    g.fill();
  }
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
  // The TCP triad, 80 mm.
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

function say(reply) {
  state.lastReply = reply;
  const m = $('message');
  m.className = 'message ' + (reply.ok ? 'ok' : 'err');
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

function setupButtons() {
  const on = (id, f) => $(id).addEventListener('click', f);
  on('power-on', () => post('/api/cmd/power', { on: true }));
  on('power-off', () => post('/api/cmd/power', { on: false }));
  on('home', () => post('/api/cmd/home'));
  on('reset', () => post('/api/cmd/reset'));
  on('mode-t1', () => post('/api/cmd/mode', { mode: 't1' }));
  on('mode-auto', () => post('/api/cmd/mode', { mode: 'auto' }));
  on('stop', () => post('/api/cmd/stop'));
  on('release', () => post('/api/release'));
  // The emergency stop acts on press, not on release of the mouse button.
  const estop = () => { state.estopAt = performance.now(); post('/api/estop', { pressed: true }); };
  $('estop').addEventListener('pointerdown', estop);
  $('estop').addEventListener('keydown', (e) => { if (e.key === ' ' || e.key === 'Enter') estop(); });
  on('estop-release', () => post('/api/estop', { pressed: false }));
  on('trail-clear', () => { trail = []; drawArm(); });
  $('io-enabling').addEventListener('change', (e) => post('/api/io', { enabling: e.target.value }));
  $('io-door').addEventListener('change', (e) => post('/api/io', { door_closed: e.target.checked }));
  $('io-curtain').addEventListener('change', (e) => post('/api/io', { light_curtain_clear: e.target.checked }));
  $('robot').addEventListener('change', (e) => {
    robot = e.target.value;
    const u = new URL(location.href);
    u.searchParams.set('robot', robot);
    window.history.replaceState(null, '', u);
    trail = []; samples = []; view = null;
    connect();
  });
}

// Jogging: while a jog button is held, a twist every 50 ms (the controller stops the jog
// 100 ms after the last one); on release, a zero twist.
let jogTimer = null;
let jogBusy = false;
function twist(axis) {
  const mm = Number($('jog-speed').value);
  const deg = Math.min(45, mm / 5);
  const lin = [0, 0, 0], ang = [0, 0, 0];
  const sign = axis.endsWith('+') ? 1 : -1;
  const k = { x: 0, y: 1, z: 2 }[axis.replace(/^r/, '')[0]];
  if (axis.startsWith('r')) ang[k] = sign * deg; else lin[k] = sign * mm;
  return { linear_mm_s: lin, angular_deg_s: ang };
}
function jogStart(axis, button) {
  jogStop();
  button.classList.add('active');
  const send = async () => {
    if (jogBusy) return;
    jogBusy = true;
    const r = await post('/api/jog', twist(axis), true);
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
  document.querySelectorAll('[data-jog]').forEach((b) => b.classList.remove('active'));
  post('/api/jog', { linear_mm_s: [0, 0, 0], angular_deg_s: [0, 0, 0] }, true);
}
function setupJog() {
  document.querySelectorAll('[data-jog]').forEach((b) => {
    b.addEventListener('pointerdown', (e) => { b.setPointerCapture(e.pointerId); jogStart(b.dataset.jog, b); });
    for (const ev of ['pointerup', 'pointercancel', 'lostpointercapture']) b.addEventListener(ev, jogStop);
  });
  window.addEventListener('blur', jogStop);
  document.addEventListener('visibilitychange', () => { if (document.hidden) jogStop(); });
}

// The robots seen (a replay shows as "replay").
async function robots() {
  try {
    const r = await (await fetch('/api/robots')).json();
    if (!robot) robot = r.default;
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
setupJog();
drawArm();
drawPlot();
robots().then(connect);
setInterval(robots, 2000);
