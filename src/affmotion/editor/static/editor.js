// affmotion edit: the page. One websocket to the server (its URL carries the token, as this page's does).
// The server owns the session; the page keeps the motion as its B-spline (knots, coefficients), evaluates
// it where it draws, and sends moves. While a keyframe is dragged the page shows the dragged pose at once
// and sends the latest pose whenever the last reply has come: moves never queue up, and the motion follows
// as fast as the server re-optimises. On many keyframes a reply carries only what changed (a window of
// control points); the whole problem's optimum follows when the server has finished it.
"use strict";

const $ = (id) => document.getElementById(id);
const COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
const PAIR_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];
const GHOSTS = 11;          // ghosts drawn across the timeline's visible window of time
const SHAPES_AT_MOST = 150; // keyframes drawn with their shape; beyond, a window around the selection
const KNOBS_AT_MOST = 400;  // keyframes drawn with a grabbable knob; beyond, dots
const SAMPLES_TARGET = 6000; // motion samples for the trajectories (at least 2 per knot span)

const app = {
  setup: null,        // the server's setup message
  server: null,       // the state: times, keyframes, knots, degree, coefficients (flat), scalars
  samples: null,      // {t: Float64Array, frames: Float64Array (S × D)} of the motion
  seq: 0,
  inflight: null,     // {seq, sent} of the edit waiting for its reply
  pending: null,      // the latest drag message not sent yet
  preview: new Map(), // index -> matrix: dragged keyframes as the page shows them
  selected: [0],      // the first is the one whose handles and numbers are shown
  dragging: false,
  frameTimes: [], drawTimes: [], playTimes: [], handlerTimes: [],
  lastFrame: null,
  dirty: true, innerDirty: true,
  moves: 0,
  continuing: false,  // whether the next drag message continues a drag already sent
  errors: [],
  view: null,         // 2D: {scale, ox, oy}
  three: null,        // 3D: the three.js objects
  playhead: 0, playing: false, drawnPose: null,
  timeline: null,     // {t0, t1}: the visible range of time
  show: { grid: true, paths: true, ghosts: true, object: true, keys: true },
};
window.__editor = app;
app.send = (message) => send(message);  // for tests and the console
app.idle = () => !app.inflight && !app.pending && !app.dragging;
app.settled = () => app.idle() && app.server && app.server.settled;
app.drawNow = () => { const t0 = performance.now(); if (app.setup.dim === 2) draw2d(); else draw3d(); const t1 = performance.now(); drawTimeline(); return [t1 - t0, performance.now() - t1]; };

// --- the connection ------------------------------------------------------------------------

const socketUrl = new URL("ws", location.href);
socketUrl.protocol = location.protocol === "https:" ? "wss:" : "ws:";
const ws = new WebSocket(socketUrl);

function send(message) {
  message.seq = ++app.seq;
  ws.send(JSON.stringify(message));
  return message.seq;
}

// The first message of a drag starts an undo step; the later ones continue it (drag: true).
function startDrag() { app.continuing = false; }

function sendDragged(message) {
  app.pending = message;
  flush();
}

function flush() {
  if (app.inflight || !app.pending || ws.readyState !== WebSocket.OPEN) return;
  const message = app.pending;
  app.pending = null;
  message.drag = app.continuing;
  app.continuing = true;
  app.inflight = { seq: send(message), sent: performance.now() };
}

ws.addEventListener("message", (event) => {
  const started = performance.now();
  handleMessage(JSON.parse(event.data));
  app.handlerTimes.push(performance.now() - started);
});
ws.addEventListener("close", () => say("connection to the server closed", "error"));

function handleMessage(message) {
  if (app.inflight && message.seq === app.inflight.seq) {
    $("rtt").textContent = (performance.now() - app.inflight.sent).toFixed(1);
    app.inflight = null;
  }
  if (message.type === "setup") setUp(message);
  else if (message.type === "state") receive(message);
  else if (message.type === "error") {
    app.errors.push(message.message);
    say(message.message, "error");
    if (!app.pending && !app.dragging) app.preview.clear(); // a refused drag: show the keyframes as the server has them
    app.dirty = true;
  } else if (message.type === "saved") {
    say(`written: ${message.path}`, "ok");
    if (app.server) app.server.unsaved = message.unsaved;
  } else if (message.type === "confirm") ask(message);
  flush();
}

function say(text, kind) {
  const line = $("message");
  line.textContent = text;
  line.className = kind || "";
}

function ask(message) {
  $("confirm-text").textContent = message.message;
  $("confirm").hidden = false;
  app.confirming = message.request;
}
$("confirm-yes").addEventListener("click", () => { $("confirm").hidden = true; if (app.confirming) send(app.confirming); app.confirming = null; });
$("confirm-no").addEventListener("click", () => { $("confirm").hidden = true; app.confirming = null; say("not written", ""); });

// --- the state and the spline ------------------------------------------------------------------

function receive(state) {
  const s = app.server;
  if (state.full) {
    const d = state.keyframes[0].length - 1, D = d * (d + 1);
    app.server = {
      ...state, d, D, n: state.coefficients.length,
      knots: Float64Array.from(state.knots),
      coef: Float64Array.from(state.coefficients.flat(2)),
      work: new Float64Array((state.degree + 1) * D),
    };
    delete app.server.coefficients;
    computeSamples(null);
  } else {
    Object.assign(s, scalars(state));
    for (const [index, matrix] of Object.entries(state.changed)) s.keyframes[Number(index)] = matrix;
    const patch = state.patch;
    if (patch.coefficients.length) {
      s.coef.set(patch.coefficients.flat(2), patch.first * s.D);
      const p = s.degree;
      computeSamples([s.knots[patch.first], s.knots[Math.min(patch.first + patch.coefficients.length + p, s.knots.length - 1)]]);
    }
  }
  app.moves += 1;
  if (!app.dragging && !app.pending) app.preview.clear();
  const count = app.server.keyframes.length;
  app.selected = app.selected.filter((i) => i < count);
  if (!app.selected.length) app.selected = [count - 1];
  if (!app.timeline || state.full && (app.timeline.domain0 !== app.server.knots[0] || app.timeline.domain1 !== app.server.knots[app.server.knots.length - 1])) resetTimeline();
  showStats();
  if (!app.view && app.setup && app.setup.dim === 2) fitView();
  if (app.three) syncThree();
  if (!app.dragging) showNumbers();
  app.innerDirty = true;
  app.dirty = true;
}

function scalars(state) {
  const out = { ...state };
  for (const key of ["changed", "patch", "full", "seq"]) delete out[key];
  return out;
}

function showStats() {
  const s = app.server;
  const number = (x, digits = 6) => (x === null || x === undefined ? "…" : Number(x).toPrecision(digits));
  $("value").textContent = number(s.value);
  $("bound").textContent = s.settled ? number(s.lower_bound) : "…";
  $("ratio").textContent = s.settled ? number(s.ratio, 5) : "…";
  $("converged").textContent = !s.settled ? "window re-optimised; settling the whole motion…" : s.converged ? "yes" : `no (${s.message})`;
  $("iterations").textContent = s.iterations;
  $("ms").textContent = s.ms.toFixed(1);
  $("count").textContent = s.keyframes.length;
  $("order").value = String(s.order);
  $("energy").value = String(s.energy);
  $("knots").value = String(s.knots_per_interval);
  $("undo").disabled = !s.can_undo;
  $("redo").disabled = !s.can_redo;
  $("delete").disabled = s.keyframes.length <= 2;
}

// The knot span of t: knots[span] <= t < knots[span + 1], p <= span < n.
function spanOf(t) {
  const s = app.server, k = s.knots, p = s.degree, n = s.n;
  if (t >= k[n]) return n - 1;
  let lo = p, hi = n - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (k[mid] <= t) lo = mid; else hi = mid - 1;
  }
  return lo;
}

// De Boor's algorithm: the D entries of [A | v](t) into out[at ...].
function evaluate(t, out, at) {
  const s = app.server, p = s.degree, k = s.knots, D = s.D, c = s.coef, w = s.work;
  t = Math.min(Math.max(t, k[0]), k[k.length - 1]);
  const span = spanOf(t);
  for (let j = 0; j <= p; j++) for (let e = 0; e < D; e++) w[j * D + e] = c[(span - p + j) * D + e];
  for (let r = 1; r <= p; r++) {
    for (let j = p; j >= r; j--) {
      const i = span - p + j;
      const alpha = (t - k[i]) / (k[i + p + 1 - r] - k[i]);
      for (let e = 0; e < D; e++) w[j * D + e] = (1 - alpha) * w[(j - 1) * D + e] + alpha * w[j * D + e];
    }
  }
  for (let e = 0; e < D; e++) out[at + e] = w[p * D + e];
}

// The homogeneous matrix of the motion at t.
function poseAt(t) {
  const s = app.server, d = s.d, flat = new Float64Array(s.D);
  evaluate(t, flat, 0);
  const m = [];
  for (let r = 0; r < d; r++) m.push(Array.from(flat.subarray(r * (d + 1), (r + 1) * (d + 1))));
  m.push([...Array(d).fill(0), 1]);
  return m;
}
app.poseAt = poseAt;

// Samples of the motion, a few per knot span (level of detail: about SAMPLES_TARGET in all); only those in
// `range` ([lo, hi]) are evaluated again after a patch.
function computeSamples(range) {
  const s = app.server, k = s.knots, p = s.degree;
  if (!range || !app.samples) {
    const spans = [];
    for (let i = p; i < s.n; i++) if (k[i + 1] > k[i]) spans.push(i);
    const per = Math.max(2, Math.min(24, Math.ceil(SAMPLES_TARGET / spans.length)));
    const t = [];
    for (const i of spans) for (let j = 0; j < per; j++) t.push(k[i] + (k[i + 1] - k[i]) * j / per);
    t.push(k[s.n]);
    app.samples = { t: Float64Array.from(t), frames: new Float64Array(t.length * s.D) };
    range = [k[0], k[k.length - 1]];
  }
  const { t, frames } = app.samples;
  let j = lowerBound(t, range[0]);
  for (; j < t.length && t[j] <= range[1]; j++) evaluate(t[j], frames, j * s.D);
}

function lowerBound(array, x) {
  let lo = 0, hi = array.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (array[mid] < x) lo = mid + 1; else hi = mid; }
  return lo;
}

// --- matrices ----------------------------------------------------------------------------

const clone = (m) => m.map((row) => row.slice());

function apply(m, p) {
  const d = p.length, out = new Array(d);
  for (let r = 0; r < d; r++) {
    let s = m[r][d];
    for (let c = 0; c < d; c++) s += m[r][c] * p[c];
    out[r] = s;
  }
  return out;
}

function multiply(a, b) {
  const n = a.length;
  return a.map((row, r) => Array.from({ length: n }, (_, c) => row.reduce((s, x, k) => s + x * b[k][c], 0)));
}

function inverse(m) {
  // Gauss–Jordan with partial pivoting (3×3 or 4×4 homogeneous matrices).
  const n = m.length, a = m.map((row, r) => [...row, ...Array.from({ length: n }, (_, c) => (c === r ? 1 : 0))]);
  for (let c = 0; c < n; c++) {
    let best = c;
    for (let r = c + 1; r < n; r++) if (Math.abs(a[r][c]) > Math.abs(a[best][c])) best = r;
    [a[c], a[best]] = [a[best], a[c]];
    const pivot = a[c][c];
    for (let k = 0; k < 2 * n; k++) a[c][k] /= pivot;
    for (let r = 0; r < n; r++) if (r !== c) { const f = a[r][c]; for (let k = 0; k < 2 * n; k++) a[r][k] -= f * a[c][k]; }
  }
  return a.map((row) => row.slice(n));
}

function keyMatrix(i) {
  return app.preview.get(i) || app.server.keyframes[i];
}

// The selected keyframes when a drag starts: what every move of the drag changes.
function dragBases() {
  return new Map(app.selected.map((i) => [i, clone(keyMatrix(i))]));
}

// A change of the first selected keyframe from `before` to `after`, made to every selected one (as they
// were at the drag's start, `bases`): K -> D K with D = after · before⁻¹ (the same move, turn and stretch
// in the world's axes).
function moveSelected(before, after, drag, bases) {
  const D = multiply(after, inverse(before));
  const indices = app.selected.slice(), matrices = [];
  for (const i of indices) {
    const m = i === indices[0] ? after : multiply(D, bases ? bases.get(i) : app.server.keyframes[i]);
    m[m.length - 1] = [...Array(m.length - 1).fill(0), 1];
    matrices.push(m);
    app.preview.set(i, m);
    app.previewVersion = (app.previewVersion || 0) + 1;
  }
  const message = indices.length === 1 ? { type: "move", index: indices[0], matrix: matrices[0] } : { type: "move", indices, matrices };
  if (drag) sendDragged(message);
  else { message.drag = false; app.inflight = { seq: send(message), sent: performance.now() }; }
  app.dirty = true;
}

// L = R U: R a rotation, U upper triangular (scales on its diagonal, shears above); the last scale takes
// the sign of det L.
function decompose(m) {
  const d = m.length - 1;
  const col = (c) => Array.from({ length: d }, (_, r) => m[r][c]);
  const dot = (a, b) => a.reduce((s, x, k) => s + x * b[k], 0);
  const q = [], U = Array.from({ length: d }, () => Array(d).fill(0));
  for (let c = 0; c < d; c++) {
    let u = col(c);
    for (let k = 0; k < c; k++) { U[k][c] = dot(q[k], col(c)); u = u.map((x, r) => x - U[k][c] * q[k][r]); }
    U[c][c] = Math.hypot(...u);
    q.push(u.map((x) => x / (U[c][c] || 1)));
  }
  const R = Array.from({ length: d }, (_, r) => q.map((qc) => qc[r]));
  if (determinant(R) < 0) { for (let r = 0; r < d; r++) R[r][d - 1] *= -1; for (let c = d - 1; c < d; c++) U[d - 1][c] *= -1; }
  const values = { t: null };
  const axes = ["x", "y", "z"].slice(0, d);
  axes.forEach((a, r) => { values[a] = m[r][d]; values["s" + a] = U[r][r]; });
  if (d === 2) { values.angle = Math.atan2(R[1][0], R[0][0]) * 180 / Math.PI; values.shear = U[0][1]; }
  else {
    const e = euler(R);
    values.rx = e[0]; values.ry = e[1]; values.rz = e[2];
    values.kxy = U[0][1]; values.kxz = U[0][2]; values.kyz = U[1][2];
  }
  return values;
}

function determinant(R) {
  return R.length === 2 ? R[0][0] * R[1][1] - R[0][1] * R[1][0]
    : R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1]) - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0]) + R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0]);
}

// Euler angles (degrees) of R = Rx(a) Ry(b) Rz(c) (three.js's "XYZ").
function euler(R) {
  const deg = 180 / Math.PI, b = Math.asin(Math.max(-1, Math.min(1, R[0][2])));
  if (Math.abs(R[0][2]) < 0.9999999) return [Math.atan2(-R[1][2], R[2][2]) * deg, b * deg, Math.atan2(-R[0][1], R[0][0]) * deg];
  return [Math.atan2(R[2][1], R[1][1]) * deg, b * deg, 0];
}

function compose(v, d) {
  const rad = Math.PI / 180;
  let R, U;
  if (d === 2) {
    const c = Math.cos(v.angle * rad), s = Math.sin(v.angle * rad);
    R = [[c, -s], [s, c]];
    U = [[v.sx, v.shear], [0, v.sy]];
  } else {
    const [a, b, g] = [v.rx * rad, v.ry * rad, v.rz * rad];
    const X = [[1, 0, 0], [0, Math.cos(a), -Math.sin(a)], [0, Math.sin(a), Math.cos(a)]];
    const Y = [[Math.cos(b), 0, Math.sin(b)], [0, 1, 0], [-Math.sin(b), 0, Math.cos(b)]];
    const Z = [[Math.cos(g), -Math.sin(g), 0], [Math.sin(g), Math.cos(g), 0], [0, 0, 1]];
    R = multiply(multiply(X, Y), Z);
    U = [[v.sx, v.kxy, v.kxz], [0, v.sy, v.kyz], [0, 0, v.sz]];
  }
  const L = multiply(R, U), axes = ["x", "y", "z"].slice(0, d);
  const m = L.map((row, r) => [...row, v[axes[r]]]);
  m.push([...Array(d).fill(0), 1]);
  return m;
}
app.decompose = decompose;
app.compose = compose;

// --- the panel of numbers ----------------------------------------------------------------------

function fieldNames(d) {
  return d === 2 ? ["t", "x", "y", "angle", "sx", "sy", "shear"]
    : ["t", "x", "y", "z", "rx", "ry", "rz", "sx", "sy", "sz", "kxy", "kxz", "kyz"];
}
const FIELD_TITLES = { t: "time", angle: "rotation (degrees)", rx: "Euler X (degrees)", ry: "Euler Y (degrees)", rz: "Euler Z (degrees)",
  shear: "shear", kxy: "shear xy", kxz: "shear xz", kyz: "shear yz", sx: "scale x", sy: "scale y", sz: "scale z" };

function buildNumbers(d) {
  $("fields").innerHTML = fieldNames(d).map((name) =>
    `<label title="${FIELD_TITLES[name] || name}">${name} <input id="field-${name}" type="number" step="any"></label>`).join("");
  for (const name of fieldNames(d)) $("field-" + name).addEventListener("change", () => typed(name));
}

function showNumbers() {
  const s = app.server;
  if (!s || !app.setup) return;
  const i = app.selected[0], values = decompose(keyMatrix(i));
  values.t = s.times[i];
  $("selection").textContent = app.selected.length > 1 ? `${i} (+${app.selected.length - 1} more)` : String(i);
  for (const name of fieldNames(s.d)) {
    const input = $("field-" + name);
    // Rounding noise (a shear of 1e-17) shows as 0: the fields are for typing, not for reading digits.
    if (document.activeElement !== input) input.value = Math.abs(values[name]) < 1e-12 ? 0 : Number(values[name].toPrecision(10));
  }
  $("field-t").disabled = app.selected.length > 1;
}

// A typed value: the selected keyframes take it (a time only for one), and move exactly as a drag would.
function typed(name) {
  const s = app.server, text = $("field-" + name).value, value = Number(text);
  if (text.trim() === "" || !Number.isFinite(value)) { say(`${name}: expected a number`, "error"); showNumbers(); return; }
  if (name === "t") { send({ type: "retime", index: app.selected[0], t: value }); return; }
  const indices = app.selected.slice();
  const matrices = indices.map((i) => { const v = decompose(s.keyframes[i]); v[name] = value; return compose(v, s.d); });
  if (indices.length === 1) send({ type: "move", index: indices[0], matrix: matrices[0] });
  else send({ type: "move", indices, matrices });
}

function select(i, add) {
  if (add) {
    const at = app.selected.indexOf(i);
    if (at >= 0 && app.selected.length > 1) app.selected.splice(at, 1);
    else if (at < 0) app.selected.unshift(i);
  } else app.selected = [i];
  showNumbers();
  if (app.three) app.three.placeHandle();
  app.dirty = true;
}
app.select = select;

// --- 2D: canvas drawing, navigation and handles ----------------------------------------------------

const canvas = $("scene");

function shapePoints2d() {
  const shape = app.setup.shape;
  return shape.polylines ? shape.polylines.flat() : shape.vertices;
}

function motionBox() {
  const s = app.server, local = shapePoints2d();
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  const add = ([x, y]) => { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); };
  const step = Math.max(1, Math.floor(s.keyframes.length / 400));
  for (let i = 0; i < s.keyframes.length; i += step) for (const p of local) add(apply(s.keyframes[i], p));
  const { frames } = app.samples;
  for (let j = 0; j < frames.length; j += s.D) add([frames[j + 2], frames[j + 5]]);
  return [x0, y0, x1, y1];
}

function fitView() {
  if (!app.server) return;
  if (app.three) { fitThree(); return; }
  const [x0, y0, x1, y1] = motionBox();
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const scale = 0.85 * Math.min(w / Math.max(x1 - x0, 1e-9), h / Math.max(y1 - y0, 1e-9));
  app.view = { scale, ox: w / 2 - scale * (x0 + x1) / 2, oy: h / 2 + scale * (y0 + y1) / 2 };
  app.dirty = true;
}
app.fitView = fitView;

const toScreen = ([x, y]) => [app.view.ox + app.view.scale * x, app.view.oy - app.view.scale * y];
const toWorld = ([u, v]) => [(u - app.view.ox) / app.view.scale, (app.view.oy - v) / app.view.scale];

const HANDLE_PX = 70, ROTATE_PX = 95, KNOB = 7;

// Handle positions (screen) of keyframe i: centre (translate), x and y tips (scale), corner (shear), knob (rotate).
function handles(i) {
  const m = keyMatrix(i);
  const o = toScreen([m[0][2], m[1][2]]);
  const col = (c) => [m[0][c], m[1][c]];
  const px = (v) => Math.hypot(v[0], v[1]) * app.view.scale;
  const a1 = HANDLE_PX / Math.max(px(col(0)), 1e-9), a2 = HANDLE_PX / Math.max(px(col(1)), 1e-9);
  const at = (w) => toScreen([m[0][2] + w[0], m[1][2] + w[1]]);
  const e1 = col(0), e2 = col(1);
  const x = at([a1 * e1[0], a1 * e1[1]]);
  const y = at([a2 * e2[0], a2 * e2[1]]);
  const corner = at([a1 * e1[0] + a2 * e2[0], a1 * e1[1] + a2 * e2[1]]);
  const n = Math.hypot(e1[0], e1[1]) || 1;
  const rotate = [o[0] - ROTATE_PX * e1[0] / n, o[1] + ROTATE_PX * e1[1] / n];
  return { translate: o, scale_x: x, scale_y: y, shear: corner, rotate, a1, a2 };
}
app.handlePosition = (i, kind) => {
  const rect = canvas.getBoundingClientRect();
  const p = handles(i)[kind];
  return [rect.left + p[0], rect.top + p[1]];
};

// The keyframes whose origin is on the screen (with a margin).
function visibleKeys() {
  const s = app.server, w = canvas.clientWidth, h = canvas.clientHeight, out = [];
  for (let i = 0; i < s.keyframes.length; i++) {
    const m = keyMatrix(i), [u, v] = toScreen([m[0][2], m[1][2]]);
    if (u > -60 && u < w + 60 && v > -60 && v < h + 60) out.push(i);
  }
  return out;
}

function drawGrid(ctx, w, h) {
  const [x0, y1] = toWorld([0, 0]), [x1, y0] = toWorld([w, h]);
  const raw = 80 / app.view.scale, step = Math.pow(10, Math.floor(Math.log10(raw)));
  const spacing = raw / step > 5 ? 5 * step : raw / step > 2 ? 2 * step : step;
  ctx.lineWidth = 1; ctx.strokeStyle = "#eee"; ctx.fillStyle = "#999"; ctx.font = "10px sans-serif";
  ctx.beginPath();
  for (let x = Math.ceil(x0 / spacing) * spacing; x <= x1; x += spacing) { const [u] = toScreen([x, 0]); ctx.moveTo(u, 0); ctx.lineTo(u, h); }
  for (let y = Math.ceil(y0 / spacing) * spacing; y <= y1; y += spacing) { const [, v] = toScreen([0, y]); ctx.moveTo(0, v); ctx.lineTo(w, v); }
  ctx.stroke();
  const [ou, ov] = toScreen([0, 0]);
  ctx.strokeStyle = "#bbb"; ctx.beginPath(); ctx.moveTo(ou, 0); ctx.lineTo(ou, h); ctx.moveTo(0, ov); ctx.lineTo(w, ov); ctx.stroke();
  ctx.fillText(`grid ${Number(spacing.toPrecision(3))}`, w - 70, h - 6);
  ctx.strokeStyle = "#d62728"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(ou, ov); ctx.lineTo(ou + 30, ov); ctx.stroke();
  ctx.strokeStyle = "#2ca02c"; ctx.beginPath(); ctx.moveTo(ou, ov); ctx.lineTo(ou, ov - 30); ctx.stroke();
}

// A point's trajectory, decimated on the screen: a vertex only where the curve has moved 1.5 pixels.
function drawTrajectory(ctx, p) {
  const { frames } = app.samples, D = app.server.D;
  const { scale, ox, oy } = app.view;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const outside = (u, v) => u < -50 || u > w + 50 || v < -50 || v > h + 50;
  ctx.beginPath();
  let lu = null, lv = null, wasOut = true;
  for (let j = 0; j < frames.length; j += D) {
    const x = frames[j] * p[0] + frames[j + 1] * p[1] + frames[j + 2];
    const y = frames[j + 3] * p[0] + frames[j + 4] * p[1] + frames[j + 5];
    const u = ox + scale * x, v = oy - scale * y, out = outside(u, v);
    if (lu !== null && Math.abs(u - lu) + Math.abs(v - lv) < 2 && j + D < frames.length) continue;
    if (lu === null || (out && wasOut)) ctx.moveTo(u, v); // off the screen: no segment to draw
    else ctx.lineTo(u, v);
    lu = u; lv = v; wasOut = out;
  }
  ctx.stroke();
}

// Level of detail: on many keyframes the trajectories of three of the object's points, not eight.
function trajectoryPoints() {
  const points = app.setup.trajectory_points;
  if (app.server.keyframes.length <= SHAPES_AT_MOST || points.length <= 3) return points;
  return [points[0], points[Math.floor(points.length / 2)], points[points.length - 1]];
}

function ghostTimes() {
  const { t0, t1 } = app.timeline;
  return Array.from({ length: GHOSTS }, (_, k) => t0 + (t1 - t0) * k / (GHOSTS - 1));
}

function draw2d() {
  const ctx = canvas.getContext("2d");
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== w * devicePixelRatio || canvas.height !== h * devicePixelRatio) {
    canvas.width = w * devicePixelRatio; canvas.height = h * devicePixelRatio;
  }
  ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const s = app.server;
  if (!s || !app.view) return;
  const shape = app.setup.shape;
  const lines = shape.polylines || shape.triangles.map((t) => [...t, t[0]].map((k) => shape.vertices[k]));
  const stroke = (m, colour, width, alpha) => {
    ctx.globalAlpha = alpha; ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath();
    for (const line of lines) line.forEach((p, k) => { const [u, v] = toScreen(apply(m, p)); k ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke();
    ctx.globalAlpha = 1;
  };
  if (app.show.grid) drawGrid(ctx, w, h);
  if (app.show.paths) {
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1;
    for (const p of trajectoryPoints()) drawTrajectory(ctx, p);
  }
  if (app.show.ghosts) for (const t of ghostTimes()) stroke(poseAt(t), "#555", 1, 0.3);
  const visible = visibleKeys(), primary = app.selected[0];
  if (app.show.keys) {
    // Level of detail: shapes for a few keyframes (a window around the selection when there are many).
    const shaped = visible.length <= SHAPES_AT_MOST ? visible : visible.filter((i) => Math.abs(i - primary) <= 10 || app.selected.includes(i));
    for (const i of shaped) stroke(keyMatrix(i), COLOURS[i % COLOURS.length], app.selected.includes(i) ? 2.5 : 1.4, 1);
    // Knobs (or, on many keyframes, small squares) in one path per colour: a fill per colour, not per keyframe.
    const knobs = visible.length <= KNOBS_AT_MOST;
    const paths = COLOURS.map(() => new Path2D());
    for (const i of visible) {
      const m = keyMatrix(i), [u, v] = toScreen([m[0][2], m[1][2]]), path = paths[i % COLOURS.length];
      if (knobs || app.selected.includes(i)) { path.moveTo(u + KNOB, v); path.arc(u, v, KNOB, 0, 2 * Math.PI); }
      else path.rect(u - 2, v - 2, 4, 4);
    }
    paths.forEach((path, k) => { ctx.fillStyle = COLOURS[k]; ctx.fill(path); });
    ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
    for (const i of app.selected) {
      const m = keyMatrix(i), [u, v] = toScreen([m[0][2], m[1][2]]);
      ctx.beginPath(); ctx.arc(u, v, KNOB, 0, 2 * Math.PI); ctx.stroke();
    }
  }
  app.drawnPose = poseAt(app.playhead);
  if (app.show.object) stroke(app.drawnPose, "#111", 3, 0.9);
  if (app.show.keys && s.keyframes[primary]) drawHandles(ctx, primary);
}

function drawHandles(ctx, i) {
  const hs = handles(i);
  ctx.strokeStyle = "#333"; ctx.lineWidth = 1;
  for (const tip of [hs.scale_x, hs.scale_y, hs.rotate]) { ctx.beginPath(); ctx.moveTo(...hs.translate); ctx.lineTo(...tip); ctx.stroke(); }
  ctx.setLineDash([3, 3]);
  ctx.beginPath(); ctx.moveTo(...hs.scale_x); ctx.lineTo(...hs.shear); ctx.lineTo(...hs.scale_y); ctx.stroke();
  ctx.setLineDash([]);
  const knob = (p, fill, square) => {
    ctx.fillStyle = fill; ctx.strokeStyle = "#222";
    ctx.beginPath();
    if (square) ctx.rect(p[0] - KNOB, p[1] - KNOB, 2 * KNOB, 2 * KNOB);
    else ctx.arc(p[0], p[1], KNOB, 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  };
  knob(hs.scale_x, "#fff", true);
  knob(hs.scale_y, "#fff", true);
  knob(hs.shear, "#ffd", false);
  knob(hs.rotate, "#dfd", false);
  ctx.beginPath(); ctx.arc(...hs.translate, ROTATE_PX, 0, 2 * Math.PI);
  ctx.strokeStyle = "#0002"; ctx.stroke();
}

function pick2d(u, v) {
  const near = (p, r) => Math.hypot(p[0] - u, p[1] - v) <= r;
  const hs = handles(app.selected[0]);
  for (const kind of ["scale_x", "scale_y", "shear", "rotate"]) if (near(hs[kind], KNOB + 4)) return { index: app.selected[0], kind };
  let best = null, distance = KNOB + 4;
  for (const i of visibleKeys()) {
    const m = keyMatrix(i), p = toScreen([m[0][2], m[1][2]]), r = Math.hypot(p[0] - u, p[1] - v);
    if (r <= distance) { best = i; distance = r; }
  }
  return best === null ? null : { index: best, kind: "translate" };
}

function dragged2d(grab, u, v) {
  const m0 = grab.matrix;
  const m = clone(m0);
  const [wx, wy] = toWorld([u, v]);
  const [sx, sy] = toWorld(grab.start);
  const o = [m0[0][2], m0[1][2]];
  const e1 = [m0[0][0], m0[1][0]], e2 = [m0[0][1], m0[1][1]];
  if (grab.kind === "translate") {
    m[0][2] = o[0] + wx - sx; m[1][2] = o[1] + wy - sy;
  } else if (grab.kind === "rotate") {
    const angle = Math.atan2(wy - o[1], wx - o[0]) - Math.atan2(sy - o[1], sx - o[0]);
    const c = Math.cos(angle), sn = Math.sin(angle);
    for (let col = 0; col < 2; col++) {
      m[0][col] = c * m0[0][col] - sn * m0[1][col];
      m[1][col] = sn * m0[0][col] + c * m0[1][col];
    }
  } else if (grab.kind === "scale_x" || grab.kind === "scale_y") {
    const e = grab.kind === "scale_x" ? e1 : e2, a = grab.kind === "scale_x" ? grab.a1 : grab.a2;
    const col = grab.kind === "scale_x" ? 0 : 1;
    const length2 = e[0] * e[0] + e[1] * e[1];
    const factor = ((wx - o[0]) * e[0] + (wy - o[1]) * e[1]) / (a * length2);
    m[0][col] = factor * e[0]; m[1][col] = factor * e[1];
  } else if (grab.kind === "shear") {
    // column 2 slides along column 1: L' = L [[1, k], [0, 1]]
    const length2 = e1[0] * e1[0] + e1[1] * e1[1];
    const k = ((wx - sx) * e1[0] + (wy - sy) * e1[1]) / (grab.a2 * length2);
    m[0][1] = e2[0] + k * e1[0]; m[1][1] = e2[1] + k * e1[1];
  }
  return m;
}

function setUp2d() {
  let grab = null, pan = null;
  canvas.addEventListener("pointerdown", (event) => {
    if (!app.server) return;
    const rect = canvas.getBoundingClientRect();
    const u = event.clientX - rect.left, v = event.clientY - rect.top;
    const hit = app.show.keys ? pick2d(u, v) : null;
    canvas.setPointerCapture(event.pointerId);
    if (!hit) { pan = { u, v, ox: app.view.ox, oy: app.view.oy }; return; }
    if (event.shiftKey) { select(hit.index, true); return; }
    if (!app.selected.includes(hit.index) || hit.kind !== "translate") select(hit.index, false);
    else if (app.selected[0] !== hit.index) { app.selected = [hit.index, ...app.selected.filter((i) => i !== hit.index)]; showNumbers(); }
    const hs = handles(hit.index);
    grab = { ...hit, start: [u, v], matrix: clone(keyMatrix(hit.index)), a1: hs.a1, a2: hs.a2, bases: dragBases() };
    app.dragging = true;
    startDrag();
    app.frameTimes = []; app.drawTimes = [];
    app.lastFrame = null;
    app.dirty = true;
  });
  canvas.addEventListener("pointermove", (event) => {
    const rect = canvas.getBoundingClientRect();
    const u = event.clientX - rect.left, v = event.clientY - rect.top;
    if (pan) { app.view.ox = pan.ox + u - pan.u; app.view.oy = pan.oy + v - pan.v; app.dirty = true; return; }
    if (!grab) return;
    moveSelected(grab.matrix, dragged2d(grab, u, v), true, grab.bases);
    showNumbers();
  });
  const release = () => {
    pan = null;
    if (!grab) return;
    grab = null;
    app.dragging = false;
    app.dirty = true;
  };
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  canvas.addEventListener("wheel", (event) => {
    event.preventDefault();
    const rect = canvas.getBoundingClientRect();
    const u = event.clientX - rect.left, v = event.clientY - rect.top, factor = Math.exp(-event.deltaY * 0.0015);
    const [x, y] = toWorld([u, v]);
    app.view.scale *= factor;
    app.view.ox = u - app.view.scale * x; app.view.oy = v + app.view.scale * y;
    app.dirty = true;
  }, { passive: false });
  $("hint").textContent = "drag a keyframe's centre to move it (shift-click selects several); square handles scale, round ones shear and rotate; wheel zooms, drag the background to pan";
}

// --- 3D: three.js with a transform gizmo ---------------------------------------------------

function softwareWebGL() {
  // Asked of a throw-away context: the canvas's own must be made by three.js with its options.
  const gl = document.createElement("canvas").getContext("webgl2") || document.createElement("canvas").getContext("webgl");
  if (!gl) return false;
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return /swiftshader|llvmpipe|software/i.test(name);
}

async function setUp3d() {
  const THREE = await import("three");
  const { OrbitControls } = await import("./vendor/three/OrbitControls.js");
  const { TransformControls } = await import("./vendor/three/TransformControls.js");
  // A software rasteriser (SwiftShader, llvmpipe: no GPU) cannot keep 60 fps with multisampling at full
  // resolution; there the view drops antialiasing and draws at one device pixel per CSS pixel.
  const software = softwareWebGL();
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: !software, preserveDrawingBuffer: true });
  app.pixelRatio = software ? 1 : devicePixelRatio;
  renderer.setClearColor(0xffffff);
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1e6);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 2.2));
  const light = new THREE.DirectionalLight(0xffffff, 1.5);
  light.position.set(3, 5, 8);
  scene.add(light);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.Float32BufferAttribute(app.setup.shape.vertices.flat(), 3));
  geometry.setIndex(app.setup.shape.triangles.flat());
  geometry.computeVertexNormals();
  const orbit = new OrbitControls(camera, canvas);
  orbit.addEventListener("change", () => { app.dirty = true; });
  const gizmo = new TransformControls(camera, canvas);
  gizmo.addEventListener("change", () => { app.dirty = true; });
  const handle = new THREE.Object3D();
  scene.add(handle);
  gizmo.attach(handle);
  scene.add(gizmo.getHelper());
  const Shaded = software ? THREE.MeshLambertMaterial : THREE.MeshStandardMaterial;
  const groups = { grid: new THREE.Group(), paths: new THREE.Group(), ghosts: new THREE.Group(), object: new THREE.Group(), keys: new THREE.Group() };
  Object.values(groups).forEach((g) => scene.add(g));
  const object = new THREE.Mesh(geometry, new Shaded({ color: 0x222222 }));
  object.matrixAutoUpdate = false;
  groups.object.add(object);
  const ghosts = new THREE.InstancedMesh(geometry, new Shaded({ color: 0x888888, transparent: true, opacity: 0.25, depthWrite: false }), GHOSTS);
  groups.ghosts.add(ghosts);
  const t = app.three = { THREE, Shaded, renderer, scene, camera, orbit, gizmo, handle, geometry, groups, object, ghosts, keys: null, framed: false, built: -1 };
  t.placeHandle = () => {
    const m = keyMatrix(app.selected[0]);
    handle.position.set(m[0][3], m[1][3], m[2][3]);
    handle.quaternion.identity();
    handle.scale.set(1, 1, 1);
    handle.updateMatrix();
    app.dirty = true;
  };
  setUpGizmo(t);
  setUpPicking(t);
  app.gizmoPosition = () => {  // the gizmo's centre in client coordinates (for tests)
    const p = handle.position.clone().project(camera);
    const rect = canvas.getBoundingClientRect();
    return [rect.left + (p.x + 1) / 2 * rect.width, rect.top + (1 - p.y) / 2 * rect.height];
  };
  app.keyPosition = (i) => {  // keyframe i's origin in client coordinates (for tests)
    const m = keyMatrix(i), p = new THREE.Vector3(m[0][3], m[1][3], m[2][3]).project(camera);
    const rect = canvas.getBoundingClientRect();
    return [rect.left + (p.x + 1) / 2 * rect.width, rect.top + (1 - p.y) / 2 * rect.height];
  };
  for (const button of document.querySelectorAll("#gizmo-modes button")) button.addEventListener("click", () => setMode(button.dataset.mode));
  $("gizmo-modes").hidden = false;
  window.addEventListener("keydown", (event) => {
    if (event.target.tagName === "INPUT") return;
    const mode = { w: "translate", e: "rotate", r: "scale" }[event.key];
    if (mode) setMode(mode);
  });
  setMode("translate");
  $("hint").textContent = "click a keyframe to select it (shift: several); drag the gizmo to move, turn or stretch them; drag elsewhere to orbit, wheel zooms";
  if (app.server) syncThree();
}

function setUpGizmo(t) {
  const { THREE, gizmo, handle, orbit } = t;
  let base = null, bases = null;
  gizmo.addEventListener("dragging-changed", (event) => {
    orbit.enabled = !event.value;
    app.dragging = event.value;
    if (event.value) {
      startDrag();
      base = clone(keyMatrix(app.selected[0]));
      bases = dragBases();
      app.frameTimes = []; app.drawTimes = []; app.lastFrame = null;
    } else {
      base = null;
      t.placeHandle();
    }
  });
  gizmo.addEventListener("objectChange", () => {
    if (!base) return;
    // new keyframe = H · T(-o) · B: the gizmo's move, turn and stretch about the keyframe's origin
    handle.updateMatrix();
    const H = new THREE.Matrix4().copy(handle.matrix);
    const o = new THREE.Vector3(base[0][3], base[1][3], base[2][3]);
    const B = new THREE.Matrix4().set(...base.flat());
    const M = H.multiply(new THREE.Matrix4().makeTranslation(-o.x, -o.y, -o.z)).multiply(B);
    const e = M.elements; // column-major
    const matrix = [0, 1, 2, 3].map((r) => [0, 1, 2, 3].map((c) => e[c * 4 + r]));
    moveSelected(base, matrix, true, bases);
    showNumbers();
  });
}

// Click (press and release without moving) on a keyframe selects it; shift-click adds or removes it.
function setUpPicking(t) {
  let down = null;
  canvas.addEventListener("pointerdown", (event) => { down = t.gizmo.axis ? null : [event.clientX, event.clientY]; });
  canvas.addEventListener("pointerup", (event) => {
    if (!down || Math.hypot(event.clientX - down[0], event.clientY - down[1]) > 4 || !t.keys) return;
    const rect = canvas.getBoundingClientRect();
    const pointer = new t.THREE.Vector2((event.clientX - rect.left) / rect.width * 2 - 1, 1 - (event.clientY - rect.top) / rect.height * 2);
    const ray = new t.THREE.Raycaster();
    ray.setFromCamera(pointer, t.camera);
    const hit = ray.intersectObject(t.keys, false)[0];
    if (hit && hit.instanceId !== undefined) { select(t.keyIndex[hit.instanceId], event.shiftKey); return; }
    if (!t.dots) return;
    ray.params.Points.threshold = t.dotPick;
    const dot = ray.intersectObject(t.dots, false)[0];
    if (dot) select(dot.index, event.shiftKey);
  });
}

function setMode(mode) {
  app.three.gizmo.setMode(mode);
  for (const button of document.querySelectorAll("#gizmo-modes button")) button.classList.toggle("active", button.dataset.mode === mode);
}

function matrix4(THREE, m) {
  return new THREE.Matrix4().set(...m.flat());
}

function syncThree() {
  const t = app.three, s = app.server, THREE = t.THREE;
  const count = s.keyframes.length;
  if (t.built !== count) {
    if (t.keys) { t.groups.keys.remove(t.keys); t.keys.dispose(); }
    if (t.dots) { t.groups.keys.remove(t.dots); t.dots.geometry.dispose(); t.dots = null; }
    // Level of detail: on many keyframes, shapes for a window around the selection and a dot for every one.
    const many = count > SHAPES_AT_MOST;
    t.keys = new THREE.InstancedMesh(t.geometry, new t.Shaded({ color: 0xffffff, side: THREE.DoubleSide }), many ? 64 : count);
    t.keyIndex = Array.from({ length: many ? 64 : count }, (_, k) => k);
    t.groups.keys.add(t.keys);
    if (many) {
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.Float32BufferAttribute(new Float32Array(count * 3), 3));
      const colours = new Float32Array(count * 3), colour = new THREE.Color();
      for (let i = 0; i < count; i++) colour.set(COLOURS[i % COLOURS.length]).toArray(colours, 3 * i);
      geometry.setAttribute("color", new THREE.Float32BufferAttribute(colours, 3));
      t.dots = new THREE.Points(geometry, new THREE.PointsMaterial({ size: 4, sizeAttenuation: false, vertexColors: true }));
      t.groups.keys.add(t.dots);
    }
    for (const g of [t.groups.paths]) for (const child of [...g.children]) { g.remove(child); child.geometry.dispose(); }
    const grey = new THREE.LineBasicMaterial({ color: 0x999999 });
    for (const _ of trajectoryPoints()) {
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.Float32BufferAttribute(new Float32Array(app.samples.t.length * 3), 3));
      t.groups.paths.add(new THREE.Line(geometry, grey));
    }
    t.built = count;
  }
  // Level of detail: at most about 1500 vertices a trajectory (a software rasteriser pays per vertex).
  const { frames } = app.samples, D = s.D, S = app.samples.t.length, stride = Math.ceil(S / 1000);
  const vertices = Math.ceil(S / stride);
  t.groups.paths.children.forEach((line, k) => {
    const p = trajectoryPoints()[k], position = line.geometry.attributes.position;
    if (position.count !== vertices) line.geometry.setAttribute("position", new THREE.Float32BufferAttribute(new Float32Array(vertices * 3), 3));
    const array = line.geometry.attributes.position.array;
    for (let j = 0, n = 0; j < frames.length; j += D * stride, n += 3) {
      for (let r = 0; r < 3; r++) array[n + r] = frames[j + 4 * r] * p[0] + frames[j + 4 * r + 1] * p[1] + frames[j + 4 * r + 2] * p[2] + frames[j + 4 * r + 3];
    }
    line.geometry.attributes.position.needsUpdate = true;
    line.geometry.computeBoundingSphere();
  });
  if (!app.dragging) t.placeHandle();
  if (!t.framed) { fitThree(); t.framed = true; }
  app.dirty = true;
}

function fitThree() {
  const t = app.three, s = app.server, THREE = t.THREE;
  const box = new THREE.Box3();
  const step = Math.max(1, Math.floor(s.keyframes.length / 400));
  for (let i = 0; i < s.keyframes.length; i += step) for (const p of app.setup.shape.vertices) box.expandByPoint(new THREE.Vector3(...apply(s.keyframes[i], p)));
  const centre = box.getCenter(new THREE.Vector3());
  const size = Math.max(box.getSize(new THREE.Vector3()).length(), 1e-6);
  t.camera.position.copy(centre).add(new THREE.Vector3(0.25 * size, -1.0 * size, 0.55 * size));
  t.camera.near = size / 1000; t.camera.far = size * 100; t.camera.updateProjectionMatrix();
  t.orbit.target.copy(centre);
  t.orbit.update();
  // Grid and axes in the xy-plane, spaced to the motion's size.
  for (const child of [...t.groups.grid.children]) t.groups.grid.remove(child);
  const extent = Math.pow(10, Math.ceil(Math.log10(size)));
  const grid = new THREE.GridHelper(2 * extent, 20, 0xbbbbbb, 0xe4e4e4);
  grid.rotation.x = Math.PI / 2;
  grid.position.set(Math.round(centre.x / (extent / 10)) * (extent / 10), Math.round(centre.y / (extent / 10)) * (extent / 10), box.min.z);
  t.groups.grid.add(grid, new THREE.AxesHelper(extent / 5));
  app.dirty = true;
}

function draw3d() {
  const t = app.three;
  if (!t || !app.server) return;
  const THREE = t.THREE, s = app.server;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const size = t.renderer.getSize(new THREE.Vector2());
  if (size.x !== w || size.y !== h) { t.renderer.setPixelRatio(app.pixelRatio); t.renderer.setSize(w, h, false); t.camera.aspect = w / h; t.camera.updateProjectionMatrix(); }
  // The keyframes' instances change only with the state, a drag or the selection: not while playing.
  const version = `${app.moves}/${app.previewVersion}/${app.selected.join(",")}`;
  if (t.keysVersion !== version) {
    const colour = new THREE.Color(), m = new THREE.Matrix4(), count = s.keyframes.length;
    let slots;
    if (t.dots) {  // the shapes of the selection and of a window around the first selected
      const near = [];
      for (let i = Math.max(0, app.selected[0] - 10); i <= Math.min(count - 1, app.selected[0] + 10); i++) near.push(i);
      slots = [...new Set([...app.selected, ...near])].slice(0, t.keyIndex.length);
      t.keys.count = slots.length;
      const array = t.dots.geometry.attributes.position.array;
      for (let i = 0; i < count; i++) { const k = keyMatrix(i); array[3 * i] = k[0][3]; array[3 * i + 1] = k[1][3]; array[3 * i + 2] = k[2][3]; }
      t.dots.geometry.attributes.position.needsUpdate = true;
      t.dots.geometry.computeBoundingSphere();
      t.dotPick = 0.01 * (t.dots.geometry.boundingSphere.radius || 1);
    } else slots = [...Array(count).keys()];
    slots.forEach((i, k) => {
      t.keyIndex[k] = i;
      t.keys.setMatrixAt(k, m.set(...keyMatrix(i).flat()));
      t.keys.setColorAt(k, colour.set(app.selected.includes(i) ? "#ffbf00" : COLOURS[i % COLOURS.length]));
    });
    t.keys.instanceMatrix.needsUpdate = true;
    if (t.keys.instanceColor) t.keys.instanceColor.needsUpdate = true;
    t.keys.computeBoundingSphere();
    t.keysVersion = version;
  }
  ghostTimes().forEach((time, k) => t.ghosts.setMatrixAt(k, matrix4(THREE, poseAt(time))));
  t.ghosts.instanceMatrix.needsUpdate = true;
  t.ghosts.computeBoundingSphere();
  app.drawnPose = poseAt(app.playhead);
  t.object.matrix.copy(matrix4(THREE, app.drawnPose));
  for (const [name, group] of Object.entries(t.groups)) group.visible = app.show[name];
  t.renderer.render(t.scene, t.camera);
}

// --- the timeline ------------------------------------------------------------------------------

const timeline = $("timeline");
const RULER = 20, KEY_Y = 48;

function resetTimeline() {
  const k = app.server.knots, t0 = k[0], t1 = k[k.length - 1];
  app.timeline = { t0, t1, domain0: t0, domain1: t1 };
  app.playhead = Math.min(Math.max(app.playhead, t0), t1);
}

// The timeline's width is read once a frame (reading clientWidth per keyframe costs milliseconds on thousands).
let timelineWidth = 800;
const timeToX = (t) => 10 + (timelineWidth - 20) * (t - app.timeline.t0) / (app.timeline.t1 - app.timeline.t0);
const xToTime = (x) => app.timeline.t0 + (x - 10) * (app.timeline.t1 - app.timeline.t0) / (timelineWidth - 20);

function drawTimeline() {
  const ctx = timeline.getContext("2d"), w = timeline.clientWidth, h = timeline.clientHeight;
  timelineWidth = w;
  if (timeline.width !== w * devicePixelRatio || timeline.height !== h * devicePixelRatio) { timeline.width = w * devicePixelRatio; timeline.height = h * devicePixelRatio; }
  ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const s = app.server, { t0, t1 } = app.timeline;
  ctx.fillStyle = "#f0f0f0"; ctx.fillRect(0, 0, w, RULER);
  const raw = 90 * (t1 - t0) / w, step = Math.pow(10, Math.floor(Math.log10(raw)));
  const spacing = raw / step > 5 ? 5 * step : raw / step > 2 ? 2 * step : step;
  ctx.strokeStyle = "#bbb"; ctx.fillStyle = "#555"; ctx.font = "10px sans-serif"; ctx.lineWidth = 1;
  ctx.beginPath();
  for (let t = Math.ceil(t0 / spacing) * spacing; t <= t1; t += spacing) { const x = timeToX(t); ctx.moveTo(x, RULER - 6); ctx.lineTo(x, RULER); ctx.fillText(Number(t.toPrecision(6)), x + 2, 10); }
  ctx.stroke();
  const first = lowerBound(s.times, t0), last = lowerBound(s.times, t1 + 1e-12);
  const dense = (last - first) > w / 6; // then ticks, not diamonds: zoom in to grab one
  ctx.strokeStyle = "#ccc"; ctx.beginPath(); ctx.moveTo(0, KEY_Y); ctx.lineTo(w, KEY_Y); ctx.stroke();
  const paths = COLOURS.map(() => new Path2D()), chosen = new Path2D();
  for (let i = first; i < last; i++) {
    const t = app.retiming && app.retiming.index === i ? app.retiming.t : s.times[i], x = timeToX(t);
    const path = app.selected.includes(i) ? chosen : paths[i % COLOURS.length];
    if (dense && path !== chosen) { path.rect(x, KEY_Y - 5, 1, 10); continue; }
    path.moveTo(x, KEY_Y - 7); path.lineTo(x + 6, KEY_Y); path.lineTo(x, KEY_Y + 7); path.lineTo(x - 6, KEY_Y); path.closePath();
  }
  paths.forEach((path, k) => { ctx.fillStyle = COLOURS[k]; ctx.fill(path); });
  ctx.fillStyle = "#000"; ctx.fill(chosen);
  const x = timeToX(app.playhead);
  ctx.strokeStyle = "#e00"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, h); ctx.stroke();
  ctx.fillStyle = "#e00"; ctx.fillText(`t = ${app.playhead.toPrecision(5)}`, Math.min(x + 4, w - 70), h - 6);
  const shown = String(Number(app.playhead.toPrecision(8))), field = $("playhead");
  if (document.activeElement !== field && field.value !== shown) field.value = shown;
}

app.timeHandlePosition = (i) => {
  const rect = timeline.getBoundingClientRect();
  timelineWidth = timeline.clientWidth;
  return [rect.left + timeToX(app.server.times[i]), rect.top + KEY_Y];
};
app.rulerPosition = (t) => {
  const rect = timeline.getBoundingClientRect();
  timelineWidth = timeline.clientWidth;
  return [rect.left + timeToX(t), rect.top + RULER / 2];
};

function setPlayhead(t) {
  app.playhead = Math.min(Math.max(t, app.timeline.domain0), app.timeline.domain1);
  app.dirty = true;
}
app.setPlayhead = setPlayhead;

function setUpTimeline() {
  let grab = null;
  timeline.addEventListener("pointerdown", (event) => {
    if (!app.server) return;
    const rect = timeline.getBoundingClientRect(), x = event.clientX - rect.left, y = event.clientY - rect.top;
    timeline.setPointerCapture(event.pointerId);
    if (y < RULER) { grab = { kind: "scrub" }; setPlayhead(xToTime(x)); return; }
    const s = app.server, i = nearestTime(x);
    if (i !== null && Math.abs(timeToX(s.times[i]) - x) <= 7) {
      select(i, event.shiftKey);
      if (event.shiftKey) return;
      grab = { kind: "retime", index: i };
      app.retiming = { index: i, t: s.times[i] };
      app.dragging = true;
      startDrag();
      return;
    }
    grab = { kind: "pan", x, t0: app.timeline.t0, t1: app.timeline.t1 };
  });
  timeline.addEventListener("pointermove", (event) => {
    if (!grab) return;
    const rect = timeline.getBoundingClientRect(), x = event.clientX - rect.left;
    if (grab.kind === "scrub") setPlayhead(xToTime(x));
    else if (grab.kind === "pan") {
      const shift = (grab.x - x) * (grab.t1 - grab.t0) / (timeline.clientWidth - 20);
      app.timeline.t0 = grab.t0 + shift; app.timeline.t1 = grab.t1 + shift;
      app.dirty = true; app.innerDirty = true;
    } else {
      const s = app.server, i = grab.index, times = s.times;
      const lo = i > 0 ? times[i - 1] : -Infinity, hi = i + 1 < times.length ? times[i + 1] : Infinity;
      const margin = 1e-3 * Math.min(i > 0 ? times[i] - lo : Infinity, i + 1 < times.length ? hi - times[i] : Infinity);
      const t = Math.min(Math.max(xToTime(x), lo + margin), hi - margin);
      app.retiming.t = t;
      sendDragged({ type: "retime", index: i, t });
      app.dirty = true;
    }
  });
  const release = () => {
    if (grab && grab.kind === "retime") { app.dragging = false; app.retiming = null; }
    grab = null;
    app.dirty = true;
  };
  timeline.addEventListener("pointerup", release);
  timeline.addEventListener("pointercancel", release);
  timeline.addEventListener("wheel", (event) => {
    event.preventDefault();
    const rect = timeline.getBoundingClientRect(), t = xToTime(event.clientX - rect.left);
    const factor = Math.exp(event.deltaY * 0.0015), { t0, t1 } = app.timeline;
    app.timeline.t0 = t - (t - t0) * factor; app.timeline.t1 = t + (t1 - t) * factor;
    app.dirty = true; app.innerDirty = true;
  }, { passive: false });
  $("play").addEventListener("click", () => togglePlay());
  $("playhead").addEventListener("change", () => { const t = Number($("playhead").value); if (Number.isFinite(t)) setPlayhead(t); });
}

function nearestTime(x) {
  const s = app.server, i = lowerBound(s.times, xToTime(x));
  let best = null;
  for (const j of [i - 1, i]) if (j >= 0 && j < s.times.length && (best === null || Math.abs(timeToX(s.times[j]) - x) < Math.abs(timeToX(s.times[best]) - x))) best = j;
  return best;
}

function togglePlay() {
  app.playing = !app.playing;
  $("play").textContent = app.playing ? "pause" : "play";
  if (app.playing) { app.playTimes = []; app.drawTimes = []; }
  app.lastPlay = null;
}
app.togglePlay = togglePlay;

function advance(now) {
  if (!app.playing) return;
  if (app.lastPlay !== null) {
    const dt = (now - app.lastPlay) / 1000 * Number($("speed").value);
    app.playTimes.push(now - app.lastPlay);
    let t = app.playhead + dt;
    const { domain0, domain1 } = app.timeline;
    if (t > domain1) {
      if ($("loop").checked) t = domain0 + (t - domain1) % (domain1 - domain0);
      else { t = domain1; togglePlay(); }
    }
    app.playhead = t;
    app.dirty = true;
  }
  app.lastPlay = now;
}

// --- the inner-product plot (the paper's FIG. 3, right), over the timeline's window ------------------

function drawInner() {
  const plot = $("inner"), s = app.server;
  const w = plot.clientWidth, h = plot.clientHeight;
  if (plot.width !== w * devicePixelRatio) { plot.width = w * devicePixelRatio; plot.height = h * devicePixelRatio; }
  const ctx = plot.getContext("2d");
  ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const q = s.test_vectors, d = s.d, count = q.length, pairs = [];
  for (let i = 0; i < count; i++) for (let j = i; j < count; j++) pairs.push([i, j]);
  const t0 = Math.max(app.timeline.t0, app.timeline.domain0), t1 = Math.min(app.timeline.t1, app.timeline.domain1);
  const N = 300, flat = new Float64Array(s.D), values = pairs.map(() => new Float64Array(N + 1));
  const gram = (A) => { const aq = q.map((v) => Array.from({ length: d }, (_, r) => v.reduce((sum, x, c) => sum + A(r, c) * x, 0))); return pairs.map(([i, j]) => aq[i].reduce((sum, x, r) => sum + x * aq[j][r], 0)); };
  for (let n = 0; n <= N; n++) {
    evaluate(t0 + (t1 - t0) * n / N, flat, 0);
    gram((r, c) => flat[r * (d + 1) + c]).forEach((g, k) => { values[k][n] = g; });
  }
  const first = lowerBound(s.times, t0), last = lowerBound(s.times, t1 + 1e-12);
  const keyStep = Math.max(1, Math.ceil((last - first) / 300));
  const keys = [];
  for (let m = first; m < last; m += keyStep) keys.push([s.times[m], gram((r, c) => s.keyframes[m][r][c])]);
  let lo = 0, hi = 1;
  for (const v of values) for (const y of v) { lo = Math.min(lo, y); hi = Math.max(hi, y); }
  const pad = 0.05 * (hi - lo || 1); lo -= pad; hi += pad;
  const X = (t) => 34 + (w - 44) * (t - t0) / (t1 - t0 || 1);
  const Y = (y) => h - 18 - (h - 28) * (y - lo) / (hi - lo);
  ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#555"; ctx.font = "10px sans-serif";
  ctx.beginPath(); ctx.moveTo(X(t0), Y(0)); ctx.lineTo(X(t1), Y(0)); ctx.stroke();
  ctx.fillText(hi.toPrecision(3), 2, Y(hi) + 10); ctx.fillText(lo.toPrecision(3), 2, Y(lo));
  ctx.fillText(`t = ${t0.toPrecision(4)}`, X(t0), h - 4); ctx.fillText(t1.toPrecision(4), X(t1) - 24, h - 4);
  pairs.forEach(([i, j], k) => {
    const colour = PAIR_COLOURS[k % PAIR_COLOURS.length];
    ctx.strokeStyle = colour; ctx.lineWidth = 1.5;
    ctx.setLineDash(i === j ? [] : [5, 3]);
    ctx.beginPath();
    values[k].forEach((y, n) => { const u = X(t0 + (t1 - t0) * n / N), v = Y(y); n ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = colour;
    for (const [t, g] of keys) { ctx.beginPath(); ctx.arc(X(t), Y(g[k]), 2.5, 0, 2 * Math.PI); ctx.fill(); }
    ctx.fillText(`g${i + 1}${j + 1}`, w - 30, 12 + 11 * k);
  });
}

// --- the animation loop -----------------------------------------------------------------------

function frame(now) {
  if (app.dragging) {
    if (app.lastFrame !== null) app.frameTimes.push(now - app.lastFrame);
    app.lastFrame = now;
    if (app.frameTimes.length) {
      const recent = app.frameTimes.slice(-30);
      $("frame").textContent = (recent.reduce((a, b) => a + b, 0) / recent.length).toFixed(1);
    }
  }
  advance(now);
  if (app.dirty && app.server) {
    const started = performance.now();
    if (app.setup.dim === 2) draw2d(); else draw3d();
    drawTimeline();
    app.dirty = false;
    if (app.dragging || app.playing) app.drawTimes.push(performance.now() - started);
  }
  // The inner products follow the motion, but not at every frame of a drag on many keyframes.
  if (app.innerDirty && app.server && (!app.dragging || !app.lastInner || now - app.lastInner > 150)) {
    drawInner();
    app.innerDirty = false;
    app.lastInner = now;
  }
  requestAnimationFrame(frame);
}

function setUp(setup) {
  app.setup = setup;
  $("source").textContent = setup.source ? `— ${setup.source}` : "";
  $("keys-path").value = setup.paths.keyframes;
  $("motion-path").value = setup.paths.motion;
  $("export-path").value = setup.paths.export;
  $("recovery").textContent = setup.recovery ? `every change is autosaved to ${setup.recovery}` : "";
  $("knots").innerHTML = Array.from({ length: setup.max_knots_per_interval + 1 }, (_, k) => `<option>${k}</option>`).join("");
  buildNumbers(setup.dim);
  setUpTimeline();
  if (setup.dim === 2) setUp2d();
  else setUp3d().catch((error) => say(`3D view failed: ${error}`, "error"));
  requestAnimationFrame(frame);
}

// --- the controls -----------------------------------------------------------------------------

$("apply").addEventListener("click", () => send({
  type: "configure",
  order: Number($("order").value),
  energy: Number($("energy").value),
  knots_per_interval: Number($("knots").value),
}));
$("add").addEventListener("click", () => {
  const times = app.server.times;
  const i = Math.min(app.selected[0], times.length - 2);
  send({ type: "insert", t: 0.5 * (times[i] + times[i + 1]) });
  app.selected = [i + 1];
});
$("delete").addEventListener("click", () => send({ type: "remove", index: app.selected[0] }));
$("undo").addEventListener("click", () => send({ type: "undo" }));
$("redo").addEventListener("click", () => send({ type: "redo" }));
$("save-keys").addEventListener("click", () => send({ type: "save", what: "keyframes", path: $("keys-path").value }));
$("save-motion").addEventListener("click", () => send({ type: "save", what: "motion", path: $("motion-path").value }));
$("export").addEventListener("click", () => send({ type: "export", path: $("export-path").value }));
$("fit").addEventListener("click", () => fitView());
for (const name of Object.keys(app.show)) {
  $("show-" + name).addEventListener("change", () => { app.show[name] = $("show-" + name).checked; app.dirty = true; });
}
window.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT" || event.target.tagName === "SELECT") return;
  if ((event.ctrlKey || event.metaKey) && event.key === "z") send({ type: "undo" });
  else if ((event.ctrlKey || event.metaKey) && event.key === "y") send({ type: "redo" });
  else if (event.key === "Delete" && app.server && app.server.keyframes.length > 2) send({ type: "remove", index: app.selected[0] });
  else if (event.key === "f") fitView();
  else if (event.key === " ") { event.preventDefault(); togglePlay(); }
});
window.addEventListener("resize", () => { app.dirty = true; app.innerDirty = true; });
// Closing the tab with edits not saved to a file: the browser asks first (they are in the recovery file too).
window.addEventListener("beforeunload", (event) => {
  if (app.server && app.server.unsaved) { event.preventDefault(); event.returnValue = ""; }
});
