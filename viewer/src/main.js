// The page of `sylva view`: one or more scenes (a map, its ground truth, the trajectory and the
// per-cuboid quality) read from the JSON block `#sylva-scenes`, drawn with three.js.
// Scene format: docs/viewer.md.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";

const status = (s) => {
  document.body.dataset.status = s;
};

// Errors show on the page (and in `data-status`, which the browser test reads).
window.addEventListener("error", (e) => fail(e.message));
window.addEventListener("unhandledrejection", (e) => fail(String(e.reason)));
const consoleError = console.error;
console.error = (...args) => {
  fail(args.map(String).join(" "));
  consoleError(...args);
};
function fail(msg) {
  status("error: " + msg);
  const el = document.getElementById("error");
  if (el) {
    el.textContent = "sylva view: " + msg;
    el.style.display = "block";
  }
}

function decode(b64, Type) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}

// Colour ramps: height (viridis, sampled), quality 0 → 1 (red, yellow, green).
const VIRIDIS = [
  [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.53], [0.207, 0.372, 0.553],
  [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
  [0.478, 0.821, 0.318], [0.741, 0.873, 0.15], [0.993, 0.906, 0.144],
];
const QUALITY = [[0.84, 0.1, 0.1], [0.95, 0.8, 0.15], [0.1, 0.65, 0.25]];
function ramp(stops, t) {
  t = Math.min(1, Math.max(0, t)) * (stops.length - 1);
  const k = Math.min(stops.length - 2, Math.floor(t));
  const f = t - k;
  const a = stops[k], b = stops[k + 1];
  return [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f];
}
const NO_VALUE = [0.55, 0.55, 0.58];
const css = (c) => `rgb(${c.map((v) => Math.round(v * 255)).join(",")})`;

// A voxel's linear index (C order over the scene's shape) as [i, j, k] (k = 0 in 2D).
function unravel(scene, v) {
  const s = scene.shape;
  let k = 0;
  if (scene.dims === 3) {
    k = v % s[2];
    v = (v - k) / s[2];
  }
  const j = v % s[1];
  return [(v - j) / s[1], j, k];
}

// One scene's voxels as world positions (cell centres; 2D maps lie on z = 0).
function centres(scene, idx) {
  const [o, r] = [scene.origin, scene.res];
  const out = new Float32Array(idx.length * 3);
  for (let n = 0; n < idx.length; n++) {
    const [i, j, k] = unravel(scene, idx[n]);
    out[3 * n] = o[0] + (i + 0.5) * r;
    out[3 * n + 1] = o[1] + (j + 0.5) * r;
    out[3 * n + 2] = scene.dims === 3 ? o[2] + (k + 0.5) * r : 0.5 * r;
  }
  return out;
}

// The cuboid (in the cuboid grid, C order) of each voxel.
function cuboidOf(scene, idx) {
  const c = scene.cuboid;
  const cs = scene.shape.map((v) => Math.floor(v / c));
  const out = new Uint32Array(idx.length);
  for (let n = 0; n < idx.length; n++) {
    const [i, j, k] = unravel(scene, idx[n]).map((v) => Math.floor(v / c));
    out[n] = scene.dims === 3 ? (i * cs[1] + j) * cs[2] + k : i * cs[1] + j;
  }
  return out;
}

const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setSize(window.innerWidth, window.innerHeight);
document.getElementById("canvas").appendChild(renderer.domElement);
const world = new THREE.Scene();
world.background = new THREE.Color(0xf4f4f0);
world.add(new THREE.HemisphereLight(0xffffff, 0x888877, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(0.4, -0.6, 1.0);
world.add(sun);
const camera = new THREE.PerspectiveCamera(50, window.innerWidth / window.innerHeight, 0.05, 2000);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = false;
controls.addEventListener("change", draw);
window.addEventListener("resize", () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
  draw();
});
function draw() {
  renderer.render(world, camera);
}

const ui = {
  scene: document.getElementById("scene"),
  colour: document.getElementById("colour"),
  style: document.getElementById("style"),
  map: document.getElementById("show-map"),
  gt: document.getElementById("show-gt"),
  path: document.getElementById("show-path"),
  legend: document.getElementById("legend"),
  info: document.getElementById("info"),
};

const scenes = JSON.parse(document.getElementById("sylva-scenes").textContent);
if (!Array.isArray(scenes) || scenes.length === 0) throw new Error("the page holds no scene");
scenes.forEach((s, k) => ui.scene.add(new Option(s.title, String(k))));
ui.scene.parentElement.style.display = scenes.length > 1 ? "" : "none";

let layers = [];
let current = null;

// Build the current scene's objects; `keepCamera` keeps the view when only the style changes.
function build(keepCamera) {
  for (const l of layers) {
    world.remove(l);
    l.geometry.dispose();
    l.material.dispose();
  }
  layers = [];
  const s = scenes[Number(ui.scene.value || 0)];
  if (!s.occ) {
    s.occ = decode(s.occupied, Uint32Array);
    s.occPos = centres(s, s.occ);
    s.occCub = cuboidOf(s, s.occ);
    s.gtPos = centres(s, decode(s.ground_truth, Uint32Array));
    s.qMeasured = decode(s.measured, Uint8Array);
    s.qPredicted = decode(s.predicted, Uint8Array);
  }
  const mode = ui.colour.value;
  const r = s.res;
  const zTop = s.dims === 3 ? s.origin[2] + s.shape[2] * r : r;
  let zMin = Infinity, zMax = -Infinity;
  for (let n = 2; n < s.occPos.length; n += 3) {
    zMin = Math.min(zMin, s.occPos[n]);
    zMax = Math.max(zMax, s.occPos[n]);
  }
  const colourOf = (n) => {
    if (mode === "height") return ramp(VIRIDIS, zMax > zMin ? (s.occPos[3 * n + 2] - zMin) / (zMax - zMin) : 0.5);
    const q = (mode === "measured" ? s.qMeasured : s.qPredicted)[s.occCub[n]];
    return q === 255 ? NO_VALUE : ramp(QUALITY, q / 254);
  };
  const count = s.occ.length;
  if (ui.style.value === "cubes") {
    const mesh = new THREE.InstancedMesh(
      new THREE.BoxGeometry(r * 0.92, r * 0.92, r * 0.92),
      new THREE.MeshLambertMaterial(),
      Math.max(1, count),
    );
    const m = new THREE.Matrix4();
    const c = new THREE.Color();
    for (let n = 0; n < count; n++) {
      m.makeTranslation(s.occPos[3 * n], s.occPos[3 * n + 1], s.occPos[3 * n + 2]);
      mesh.setMatrixAt(n, m);
      mesh.setColorAt(n, c.setRGB(...colourOf(n), THREE.SRGBColorSpace));
    }
    mesh.count = count;
    mesh.name = "map";
    layers.push(mesh);
  } else {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(s.occPos, 3));
    const cols = new Float32Array(count * 3);
    const c = new THREE.Color();
    for (let n = 0; n < count; n++) {
      c.setRGB(...colourOf(n), THREE.SRGBColorSpace);
      cols.set([c.r, c.g, c.b], 3 * n);
    }
    g.setAttribute("color", new THREE.BufferAttribute(cols, 3));
    const pts = new THREE.Points(g, new THREE.PointsMaterial({ size: r * 1.6, vertexColors: true }));
    pts.name = "map";
    layers.push(pts);
  }
  {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(s.gtPos, 3));
    const pts = new THREE.Points(
      g,
      new THREE.PointsMaterial({ size: r * 1.2, color: 0x3060d0, transparent: true, opacity: 0.45 }),
    );
    pts.name = "gt";
    layers.push(pts);
  }
  if (s.trajectory.length > 0) {
    const path = s.trajectory.map((p) => new THREE.Vector3(p[0], p[1], s.dims === 3 ? p[2] : r));
    const line = new THREE.Line(
      new THREE.BufferGeometry().setFromPoints(path),
      new THREE.LineBasicMaterial({ color: 0xdc1e1e }),
    );
    line.name = "path";
    layers.push(line);
    const dots = new THREE.Points(
      new THREE.BufferGeometry().setFromPoints(path),
      new THREE.PointsMaterial({ size: 6, sizeAttenuation: false, color: 0xdc1e1e }),
    );
    dots.name = "path";
    layers.push(dots);
    const start = new THREE.Mesh(
      new THREE.SphereGeometry(0.35, 16, 12),
      new THREE.MeshLambertMaterial({ color: 0x1eaa3c }),
    );
    start.position.copy(path[0]);
    start.name = "path";
    layers.push(start);
  }
  // The region's floor: a square of the map's extent with lines every 5 m.
  {
    const [w, h] = [s.shape[0] * r, s.shape[1] * r];
    const lines = [];
    for (let x = 0; x <= w + 1e-6; x += 5) lines.push(x, 0, 0, x, h, 0);
    for (let y = 0; y <= h + 1e-6; y += 5) lines.push(0, y, 0, w, y, 0);
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(lines, 3));
    const grid = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0xc8c8c0 }));
    grid.position.set(s.origin[0], s.origin[1], s.dims === 3 ? s.origin[2] : 0);
    grid.name = "floor";
    layers.push(grid);
  }
  for (const l of layers) world.add(l);
  visibility();
  if (!keepCamera || current !== s) {
    // Frame the map's voxels and the trajectory (the whole grid when there are none).
    const box = new THREE.Box3();
    for (let n = 0; n < s.occPos.length; n += 3) box.expandByPoint(new THREE.Vector3(s.occPos[n], s.occPos[n + 1], s.occPos[n + 2]));
    for (const p of s.trajectory) box.expandByPoint(new THREE.Vector3(p[0], p[1], s.dims === 3 ? p[2] : 0));
    if (box.isEmpty()) {
      box.set(new THREE.Vector3(s.origin[0], s.origin[1], 0), new THREE.Vector3(s.origin[0] + s.shape[0] * r, s.origin[1] + s.shape[1] * r, zTop));
    }
    const mid = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const span = Math.max(10, size.x, size.y);
    const [cx, cy] = [mid.x, mid.y];
    controls.target.set(cx, cy, s.dims === 3 ? mid.z / 2 : 0);
    camera.position.set(cx - 0.45 * span, cy - 0.65 * span, 0.5 * span);
    camera.far = 10 * span;
    camera.updateProjectionMatrix();
    controls.update();
  }
  current = s;
  legend(s, mode, zMin, zMax, count);
  draw();
}

function visibility() {
  for (const l of layers) {
    if (l.name === "map") l.visible = ui.map.checked;
    if (l.name === "gt") l.visible = ui.gt.checked;
    if (l.name === "path") l.visible = ui.path.checked;
  }
  draw();
}

function legend(s, mode, zMin, zMax, count) {
  const stops = mode === "height" ? VIRIDIS : QUALITY;
  const grad = stops.map((c, k) => `${css(c)} ${(100 * k) / (stops.length - 1)}%`).join(",");
  const [lo, hi] =
    mode === "height" ? [`${zMin.toFixed(1)} m`, `${zMax.toFixed(1)} m`] : ["0", "1"];
  const what =
    mode === "height" ? "height" : mode === "measured" ? "cuboid Q, measured" : "cuboid Q, predicted";
  ui.legend.innerHTML =
    `<div>${what}</div><div class="bar" style="background:linear-gradient(90deg,${grad})"></div>` +
    `<div class="ends"><span>${lo}</span><span>${hi}</span></div>` +
    (mode === "height" ? "" : `<div><span class="sw" style="background:${css(NO_VALUE)}"></span> not observed</div>`) +
    `<div><span class="sw" style="background:#3060d0;opacity:.6"></span> ground truth</div>` +
    `<div><span class="sw" style="background:#dc1e1e"></span> trajectory, <span class="sw" style="background:#1eaa3c"></span> start</div>`;
  const facts = Object.entries(s.facts || {})
    .map(([k, v]) => `${k} ${typeof v === "number" && !Number.isInteger(v) ? v.toFixed(3) : v}`)
    .join(" · ");
  ui.info.textContent = `${count} occupied voxels (p > ${s.threshold}) · ${s.res} m voxels · ${s.cuboid * s.res} m cuboids` +
    (facts ? " · " + facts : "");
}

ui.scene.addEventListener("change", () => build(false));
ui.colour.addEventListener("change", () => build(true));
ui.style.addEventListener("change", () => build(true));
for (const el of [ui.map, ui.gt, ui.path]) el.addEventListener("change", visibility);
// Many voxels draw faster as points.
ui.style.value = scenes[0].occupied.length * 0.75 > 4 * 400000 ? "points" : "cubes";
// The page's address can set the controls: view.html#scene=1&colour=measured&style=points&gt=1&map=0&path=0
for (const [k, v] of new URLSearchParams(location.hash.slice(1))) {
  const el = { scene: ui.scene, colour: ui.colour, style: ui.style, map: ui.map, gt: ui.gt, path: ui.path }[k];
  if (!el) throw new Error(`unknown view setting \`${k}\` in the address (scene, colour, style, map, gt, path)`);
  if (el.type === "checkbox") el.checked = v === "1";
  else if ([...el.options].some((o) => o.value === v)) el.value = v;
  else throw new Error(`view setting ${k}=${v}: allowed ${[...el.options].map((o) => o.value).join(", ")}`);
}
build(false);
status("ready");
