// affmotion edit: the page. One websocket to the server (its URL carries the token, as this page's does).
// The server owns the session; the page draws what it is sent and sends moves. While a keyframe is
// dragged the page shows the dragged pose at once and sends the latest pose whenever the last reply
// has come: moves never queue up, and the motion follows as fast as the server re-optimises.
"use strict";

const $ = (id) => document.getElementById(id);
const COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
const PAIR_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];

const app = {
  setup: null,       // the server's setup message
  server: null,      // the last state message
  seq: 0,
  inflight: null,    // {seq, sent} of the move waiting for its reply
  pending: null,     // the latest move not sent yet
  preview: null,     // {index, matrix}: the dragged keyframe as the page shows it
  selected: 0,
  dragging: false,
  frameTimes: [],    // ms between animation frames while dragging (read by the tests)
  lastFrame: null,
  dirty: true,
  moves: 0,
  continuing: false, // whether the next move continues a drag already sent
  errors: [],
  handlerTimes: [],
  drawTimes: [],     // ms of each redraw while dragging  // ms the page spent on each message from the server
  view: null,        // 2D: {scale, ox, oy}
  three: null,       // 3D: the three.js objects
};
window.__editor = app;
app.send = (message) => send(message);  // for tests and the console
app.idle = () => !app.inflight && !app.pending && !app.dragging;

// --- the connection ------------------------------------------------------------------------

const socketUrl = new URL("ws", location.href);
socketUrl.protocol = location.protocol === "https:" ? "wss:" : "ws:";
const ws = new WebSocket(socketUrl);

function send(message) {
  message.seq = ++app.seq;
  ws.send(JSON.stringify(message));
  return message.seq;
}

function sendMove(index, matrix) {
  app.pending = { type: "move", index, matrix };
  flush();
}

// The first move sent in a drag starts an undo step; the later ones continue it (drag: true).
function startDrag() {
  app.continuing = false;
}

function flush() {
  if (app.inflight || !app.pending || ws.readyState !== WebSocket.OPEN) return;
  const move = app.pending;
  app.pending = null;
  move.drag = app.continuing;
  app.continuing = true;
  app.inflight = { seq: send(move), sent: performance.now() };
}

ws.addEventListener("message", (event) => {
  const started = performance.now();
  handleMessage(JSON.parse(event.data));
  app.handlerTimes.push(performance.now() - started);
});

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
    if (!app.pending) app.preview = null; // a refused drag: show the keyframe as the server has it
    app.dirty = true;
  } else if (message.type === "saved") say(`written: ${message.path}`, "ok");
  flush();
}
ws.addEventListener("close", () => say("connection to the server closed", "error"));

function say(text, kind) {
  const line = $("message");
  line.textContent = text;
  line.className = kind || "";
}

function receive(state) {
  app.server = state;
  app.moves += 1;
  if (!app.dragging && !app.pending) app.preview = null;
  if (app.selected >= state.keyframes.length) app.selected = state.keyframes.length - 1;
  const number = (x, digits = 6) => (x === null ? "∞" : Number(x).toPrecision(digits));
  $("value").textContent = number(state.value);
  $("bound").textContent = number(state.lower_bound);
  $("ratio").textContent = number(state.ratio, 5);
  $("converged").textContent = state.converged ? "yes" : `no (${state.message})`;
  $("iterations").textContent = state.iterations;
  $("ms").textContent = state.ms.toFixed(1);
  $("order").value = String(state.order);
  $("energy").value = String(state.energy);
  $("knots").value = String(state.knots_per_interval);
  $("undo").disabled = !state.can_undo;
  $("redo").disabled = !state.can_redo;
  $("delete").disabled = state.keyframes.length <= 2;
  if (!app.dragging && app.setup && app.setup.dim === 2) fitView();
  if (app.three) syncThree();
  drawInner();
  app.dirty = true;
}

// --- matrices ----------------------------------------------------------------------------

const clone = (m) => m.map((row) => row.slice());

function apply(m, p) {
  const d = p.length;
  const out = new Array(d);
  for (let r = 0; r < d; r++) {
    let s = m[r][d];
    for (let c = 0; c < d; c++) s += m[r][c] * p[c];
    out[r] = s;
  }
  return out;
}

function keyMatrix(i) {
  if (app.preview && app.preview.index === i) return app.preview.matrix;
  return app.server.keyframes[i];
}

// --- 2D: canvas drawing and handles ---------------------------------------------------------

const canvas = $("scene");
const ctx2d = () => canvas.getContext("2d");

function shapePoints2d() {
  const shape = app.setup.shape;
  return shape.polylines ? shape.polylines.flat() : shape.vertices;
}

function fitView() {
  const s = app.server;
  const points = [];
  const local = shapePoints2d();
  for (const m of s.keyframes.concat(s.ghosts)) for (const p of local) points.push(apply(m, p));
  for (const m of s.frames) points.push([m[0][2], m[1][2]]);
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  for (const [x, y] of points) {
    x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  }
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const scale = 0.8 * Math.min(w / Math.max(x1 - x0, 1e-9), h / Math.max(y1 - y0, 1e-9));
  if (app.view && app.view.locked) return;
  app.view = { scale, ox: w / 2 - scale * (x0 + x1) / 2, oy: h / 2 + scale * (y0 + y1) / 2 };
}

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

function draw2d() {
  const ctx = ctx2d();
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== w * devicePixelRatio || canvas.height !== h * devicePixelRatio) {
    canvas.width = w * devicePixelRatio; canvas.height = h * devicePixelRatio;
    if (app.server && !app.dragging) fitView();
  }
  ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const s = app.server;
  if (!s || !app.view) return;
  const shape = app.setup.shape;
  const lines = shape.polylines || shape.triangles.map((t) => [...t, t[0]].map((k) => shape.vertices[k]));
  const stroke = (m, colour, width, alpha) => {
    ctx.globalAlpha = alpha; ctx.strokeStyle = colour; ctx.lineWidth = width;
    for (const line of lines) {
      ctx.beginPath();
      line.forEach((p, k) => { const [u, v] = toScreen(apply(m, p)); k ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  };
  // trajectories of a few points of the object
  ctx.strokeStyle = "#999"; ctx.lineWidth = 1;
  for (const p of app.setup.trajectory_points) {
    ctx.beginPath();
    s.frames.forEach((m, k) => { const [u, v] = toScreen(apply(m, p)); k ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke();
  }
  for (const m of s.ghosts) stroke(m, "#555", 1, 0.35);
  s.keyframes.forEach((_, i) => stroke(keyMatrix(i), COLOURS[i % COLOURS.length], i === app.selected ? 2.5 : 1.6, 1));
  // handles: every keyframe's centre; the selected one's full set
  s.keyframes.forEach((_, i) => {
    const hs = handles(i);
    ctx.fillStyle = COLOURS[i % COLOURS.length];
    ctx.beginPath(); ctx.arc(hs.translate[0], hs.translate[1], KNOB, 0, 2 * Math.PI); ctx.fill();
    if (i !== app.selected) return;
    ctx.strokeStyle = "#333"; ctx.lineWidth = 1;
    for (const tip of [hs.scale_x, hs.scale_y, hs.rotate]) {
      ctx.beginPath(); ctx.moveTo(...hs.translate); ctx.lineTo(...tip); ctx.stroke();
    }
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
  });
}

function pick2d(u, v) {
  const s = app.server;
  const near = (p) => Math.hypot(p[0] - u, p[1] - v) <= KNOB + 4;
  const hs = handles(app.selected);
  for (const kind of ["scale_x", "scale_y", "shear", "rotate"]) if (near(hs[kind])) return { index: app.selected, kind };
  for (let i = s.keyframes.length - 1; i >= 0; i--) if (near(handles(i).translate)) return { index: i, kind: "translate" };
  return null;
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
  let grab = null;
  canvas.addEventListener("pointerdown", (event) => {
    if (!app.server) return;
    const rect = canvas.getBoundingClientRect();
    const u = event.clientX - rect.left, v = event.clientY - rect.top;
    const hit = pick2d(u, v);
    if (!hit) return;
    app.selected = hit.index;
    const hs = handles(hit.index);
    grab = { ...hit, start: [u, v], matrix: clone(keyMatrix(hit.index)), a1: hs.a1, a2: hs.a2 };
    app.dragging = true;
    startDrag();
    app.view.locked = true;
    app.frameTimes = [];
    app.lastFrame = null;
    canvas.setPointerCapture(event.pointerId);
    app.dirty = true;
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!grab) return;
    const rect = canvas.getBoundingClientRect();
    const matrix = dragged2d(grab, event.clientX - rect.left, event.clientY - rect.top);
    app.preview = { index: grab.index, matrix };
    sendMove(grab.index, matrix);
    app.dirty = true;
  });
  const release = () => {
    if (!grab) return;
    grab = null;
    app.dragging = false;
    app.view.locked = false;
    app.dirty = true;
  };
  canvas.addEventListener("pointerup", release);
  canvas.addEventListener("pointercancel", release);
  $("hint").textContent = "drag a keyframe's centre to move it; the selected one's square handles scale, the round ones shear and rotate";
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
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: !software });
  app.pixelRatio = software ? 1 : devicePixelRatio;
  renderer.setClearColor(0xffffff);
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1000);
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
  let base = null;
  gizmo.addEventListener("dragging-changed", (event) => {
    orbit.enabled = !event.value;
    app.dragging = event.value;
    if (event.value) {
      startDrag();
      base = clone(keyMatrix(app.selected));
      app.frameTimes = []; app.lastFrame = null;
    } else {
      base = null;
      placeHandle();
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
    matrix[3] = [0, 0, 0, 1];
    app.preview = { index: app.selected, matrix };
    sendMove(app.selected, matrix);
    app.dirty = true;
  });
  function placeHandle() {
    const m = keyMatrix(app.selected);
    handle.position.set(m[0][3], m[1][3], m[2][3]);
    handle.quaternion.identity();
    handle.scale.set(1, 1, 1);
    handle.updateMatrix();
  }
  const groups = { keys: new THREE.Group(), ghosts: new THREE.Group(), paths: new THREE.Group() };
  Object.values(groups).forEach((g) => scene.add(g));
  // Lambert shading (per vertex) costs a software rasteriser far less than the physically based one.
  const Shaded = software ? THREE.MeshLambertMaterial : THREE.MeshStandardMaterial;
  app.three = { THREE, Shaded, renderer, scene, camera, orbit, gizmo, handle, geometry, groups, placeHandle, framed: false, built: -1 };
  app.gizmoPosition = () => {  // the gizmo's centre in client coordinates (for tests)
    const p = handle.position.clone().project(camera);
    const rect = canvas.getBoundingClientRect();
    return [rect.left + (p.x + 1) / 2 * rect.width, rect.top + (1 - p.y) / 2 * rect.height];
  };
  for (const button of document.querySelectorAll("#gizmo-modes button")) {
    button.addEventListener("click", () => setMode(button.dataset.mode));
  }
  $("gizmo-modes").hidden = false;
  $("key-select").addEventListener("change", () => { app.selected = Number($("key-select").value); placeHandle(); app.dirty = true; });
  window.addEventListener("keydown", (event) => {
    if (event.target.tagName === "INPUT") return;
    const mode = { w: "translate", e: "rotate", r: "scale" }[event.key];
    if (mode) setMode(mode);
  });
  setMode("translate");
  $("hint").textContent = "drag the gizmo to move, turn or stretch the selected keyframe; drag elsewhere to orbit";
  if (app.server) syncThree();
}

function setMode(mode) {
  app.three.gizmo.setMode(mode);
  for (const button of document.querySelectorAll("#gizmo-modes button")) {
    button.classList.toggle("active", button.dataset.mode === mode);
  }
}

function matrix4(THREE, m) {
  return new THREE.Matrix4().set(...m.flat());
}

function syncThree() {
  const t = app.three, s = app.server, THREE = t.THREE;
  const paths = app.setup.trajectory_points.map((p) => s.frames.map((m) => apply(m, p)));
  if (t.built !== s.keyframes.length) {
    // Build the meshes once per number of keyframes; later states only move them.
    for (const g of Object.values(t.groups)) {
      for (const child of [...g.children]) { g.remove(child); if (child.geometry !== t.geometry) child.geometry.dispose(); child.material.dispose(); }
    }
    s.keyframes.forEach((_, i) => {
      const mesh = new THREE.Mesh(t.geometry, new t.Shaded({ color: COLOURS[i % COLOURS.length], side: THREE.DoubleSide }));
      mesh.matrixAutoUpdate = false;
      mesh.userData.index = i;
      t.groups.keys.add(mesh);
    });
    const ghost = new t.Shaded({ color: 0x888888, transparent: true, opacity: 0.25, depthWrite: false });
    for (const _ of s.ghosts) {
      const mesh = new THREE.Mesh(t.geometry, ghost);
      mesh.matrixAutoUpdate = false;
      t.groups.ghosts.add(mesh);
    }
    const grey = new THREE.LineBasicMaterial({ color: 0x999999 });
    for (const path of paths) {
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.Float32BufferAttribute(path.flat(), 3));
      t.groups.paths.add(new THREE.Line(geometry, grey));
    }
    t.built = s.keyframes.length;
  }
  t.groups.ghosts.children.forEach((mesh, k) => mesh.matrix.copy(matrix4(THREE, s.ghosts[k])));
  t.groups.paths.children.forEach((line, k) => {
    const position = line.geometry.attributes.position;
    position.array.set(paths[k].flat());
    position.needsUpdate = true;
    line.geometry.computeBoundingSphere();
  });
  const select = $("key-select");
  if (select.options.length !== s.keyframes.length) {
    select.innerHTML = s.keyframes.map((_, i) => `<option value="${i}">${i} (t = ${s.times[i].toPrecision(3)})</option>`).join("");
  }
  select.value = String(app.selected);
  if (!app.dragging) t.placeHandle();
  if (!t.framed) {
    const box = new THREE.Box3();
    for (const m of s.keyframes.concat(s.ghosts)) for (const p of app.setup.shape.vertices) box.expandByPoint(new THREE.Vector3(...apply(m, p)));
    const centre = box.getCenter(new THREE.Vector3());
    const size = Math.max(box.getSize(new THREE.Vector3()).length(), 1e-6);
    t.camera.position.copy(centre).add(new THREE.Vector3(0.25 * size, -1.0 * size, 0.55 * size));
    t.camera.up.set(0, 0, 1);
    t.orbit.target.copy(centre);
    t.orbit.update();
    t.framed = true;
  }
  app.dirty = true;
}

function draw3d() {
  const t = app.three;
  if (!t || !app.server) return;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const size = t.renderer.getSize(new t.THREE.Vector2());
  if (size.x !== w || size.y !== h) { app.dirty = true; t.renderer.setPixelRatio(app.pixelRatio); t.renderer.setSize(w, h, false); t.camera.aspect = w / h; t.camera.updateProjectionMatrix(); }
  for (const mesh of t.groups.keys.children) mesh.matrix.copy(matrix4(t.THREE, keyMatrix(mesh.userData.index)));
  t.renderer.render(t.scene, t.camera);
}

// --- the inner-product plot (the paper's FIG. 3, right) -------------------------------------

function drawInner() {
  const plot = $("inner"), s = app.server;
  const w = plot.clientWidth, h = plot.clientHeight;
  plot.width = w * devicePixelRatio; plot.height = h * devicePixelRatio;
  const ctx = plot.getContext("2d");
  ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
  ctx.clearRect(0, 0, w, h);
  const all = s.inner.values.flat().concat(s.inner.keyframes.flat());
  let lo = Math.min(...all, 0), hi = Math.max(...all, 1);
  const pad = 0.05 * (hi - lo || 1); lo -= pad; hi += pad;
  const t0 = s.samples[0], t1 = s.samples[s.samples.length - 1];
  const X = (t) => 34 + (w - 44) * (t - t0) / (t1 - t0 || 1);
  const Y = (y) => h - 18 - (h - 28) * (y - lo) / (hi - lo);
  ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#555"; ctx.font = "10px sans-serif";
  for (const t of s.times) { ctx.beginPath(); ctx.moveTo(X(t), Y(lo)); ctx.lineTo(X(t), Y(hi)); ctx.stroke(); }
  ctx.beginPath(); ctx.moveTo(X(t0), Y(0)); ctx.lineTo(X(t1), Y(0)); ctx.stroke();
  ctx.fillText(hi.toPrecision(3), 2, Y(hi) + 10); ctx.fillText(lo.toPrecision(3), 2, Y(lo));
  ctx.fillText(`t = ${t0.toPrecision(3)}`, X(t0), h - 4); ctx.fillText(t1.toPrecision(3), X(t1) - 20, h - 4);
  s.inner.pairs.forEach(([i, j], k) => {
    const colour = PAIR_COLOURS[k % PAIR_COLOURS.length];
    ctx.strokeStyle = colour; ctx.lineWidth = 1.5;
    ctx.setLineDash(i === j ? [] : [5, 3]);
    ctx.beginPath();
    s.inner.values[k].forEach((y, n) => { const u = X(s.samples[n]), v = Y(y); n ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = colour;
    s.inner.keyframes[k].forEach((y, m) => { ctx.beginPath(); ctx.arc(X(s.times[m]), Y(y), 3, 0, 2 * Math.PI); ctx.fill(); });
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
  if (app.dirty) {
    const started = performance.now();
    if (app.setup && app.setup.dim === 2) draw2d();
    else draw3d();
    app.dirty = false;
    if (app.dragging) app.drawTimes.push(performance.now() - started);
  }
  requestAnimationFrame(frame);
}

function setUp(setup) {
  app.setup = setup;
  $("source").textContent = setup.source ? `— ${setup.source}` : "";
  $("keys-path").value = setup.paths.keyframes;
  $("motion-path").value = setup.paths.motion;
  $("export-path").value = setup.paths.export;
  $("knots").innerHTML = Array.from({ length: setup.max_knots_per_interval + 1 }, (_, k) => `<option>${k}</option>`).join("");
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
  const i = Math.min(app.selected, times.length - 2);
  send({ type: "insert", t: 0.5 * (times[i] + times[i + 1]) });
  app.selected = i + 1;
});
$("delete").addEventListener("click", () => send({ type: "remove", index: app.selected }));
$("undo").addEventListener("click", () => send({ type: "undo" }));
$("redo").addEventListener("click", () => send({ type: "redo" }));
$("save-keys").addEventListener("click", () => send({ type: "save", what: "keyframes", path: $("keys-path").value }));
$("save-motion").addEventListener("click", () => send({ type: "save", what: "motion", path: $("motion-path").value }));
$("export").addEventListener("click", () => send({ type: "export", path: $("export-path").value }));
window.addEventListener("keydown", (event) => {
  if (event.target.tagName === "INPUT") return;
  if ((event.ctrlKey || event.metaKey) && event.key === "z") send({ type: "undo" });
  else if ((event.ctrlKey || event.metaKey) && event.key === "y") send({ type: "redo" });
  else if (event.key === "Delete" && app.server && app.server.keyframes.length > 2) send({ type: "remove", index: app.selected });
});
window.addEventListener("resize", () => { app.dirty = true; if (app.server) drawInner(); });

