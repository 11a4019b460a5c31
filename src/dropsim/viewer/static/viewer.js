// dropsim view: the page. Frames arrive over a WebSocket (see dropsim/viewer/session.py for
// the format); the controls send JSON messages back. window.dropsim exposes the state the
// browser tests read (frame counter, last frame, last pick, errors).
import * as THREE from "three";
import { RoomEnvironment } from "three/addons/environments/RoomEnvironment.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const $ = (id) => document.getElementById(id);
const state = {
  frames: 0, rendered: 0, drawn: 0, lastFrame: null, hello: null, lastPick: null, errors: [],
  messages: [], connected: false, connections: 0, bodies: [], paused: false,
};
window.dropsim = state;

// ------------------------------------------------------------------ three.js scene
const view = $("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
renderer.toneMapping = THREE.ACESFilmicToneMapping;
renderer.outputColorSpace = THREE.SRGBColorSpace;
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x2a3038);
const pmrem = new THREE.PMREMGenerator(renderer);
{
  // The room's light, rendered once into a 64-texel cube and prefiltered for roughness
  // (pmrem.fromScene renders it at 256 texels a face: in a software GL, SwiftShader, the page
  // then loaded in 10-12 s, this way in 8-9 s).
  const room = new RoomEnvironment();
  const cube = new THREE.WebGLCubeRenderTarget(64, { type: THREE.HalfFloatType });
  new THREE.CubeCamera(0.1, 100, cube).update(renderer, room);
  scene.environment = pmrem.fromCubemap(cube.texture).texture;
  cube.dispose();
  room.dispose();
}
scene.environmentIntensity = 0.35;
renderer.toneMappingExposure = 0.9;
const camera = new THREE.PerspectiveCamera(40, 1, 0.005, 100);
camera.position.set(0.35, 0.3, 0.45);
const orbit = new OrbitControls(camera, renderer.domElement);
orbit.enableDamping = true;
// the page draws when something changed (a frame, the camera, a texture, the window), not on
// every animation frame: an idle page leaves the CPU (and a software GPU) to the simulation
let dirty = true;
function invalidate() { dirty = true; }
state.invalidate = invalidate;
orbit.addEventListener("change", invalidate);
scene.add(new THREE.HemisphereLight(0xdfe8ff, 0x3a3028, 0.25));
const sun = new THREE.DirectionalLight(0xfff4e6, 1.6);
sun.position.set(1, 2, 1.2);
scene.add(sun);
const grid = new THREE.GridHelper(2, 40, 0x556070, 0x3a424d);
scene.add(grid);

// air droplets: instanced spheres (drawn 1.5x their size so that millimetres show)
const AIR_MAX = 20000;
const airMesh = new THREE.InstancedMesh(
  new THREE.SphereGeometry(1, 10, 8),
  new THREE.MeshPhysicalMaterial({ color: 0xcfe6ff, roughness: 0.05, metalness: 0,
    transmission: 0.6, transparent: true, opacity: 0.85, ior: 1.33 }),
  AIR_MAX);
airMesh.count = 0;
airMesh.frustumCulled = false;
scene.add(airMesh);
const tmpM = new THREE.Matrix4();

function resize() {
  const w = view.clientWidth || 1, h = view.clientHeight || 1;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  invalidate();
}
window.addEventListener("resize", resize);
resize();

// ------------------------------------------------------------------ bodies
function parsePacked(buf) {
  const n = new DataView(buf).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  return { header, base: 4 + n, buf };
}
function slice(p, span) { return p.buf.slice(p.base + span[0], p.base + span[0] + span[1]); }

const WET_CHUNK = `
  #ifdef DROPSIM_WET
    float wet = texture2D(wetMap, vMapUv2).r;
    diffuseColor.rgb *= mix(1.0, 0.55, wet);
  #endif`;

function bodyMaterials(info, dataTex, normalTex) {
  const base = new THREE.MeshStandardMaterial({
    color: new THREE.Color().setRGB(...info.color, THREE.LinearSRGBColorSpace),
    roughness: 0.75, metalness: 0.0,
    transparent: info.look === "glass", opacity: info.look === "glass" ? 0.25 : 1.0 });
  // wetness darkens and polishes the body: a texture lookup added to three's shader
  base.onBeforeCompile = (sh) => {
    sh.uniforms.wetMap = { value: dataTex };
    sh.defines = { ...(sh.defines || {}), DROPSIM_WET: "" };
    sh.vertexShader = "varying vec2 vMapUv2;\n" + sh.vertexShader.replace(
      "#include <uv_vertex>", "#include <uv_vertex>\n vMapUv2 = uv;");
    sh.fragmentShader = "uniform sampler2D wetMap;\nvarying vec2 vMapUv2;\n" +
      sh.fragmentShader.replace("#include <color_fragment>", "#include <color_fragment>" + WET_CHUNK);
  };
  // the water: a thin refracting film where the coverage is, shaped by the live normal map
  const water = new THREE.MeshPhysicalMaterial({
    color: 0xffffff, roughness: 0.03, metalness: 0.0, transmission: 1.0, ior: 1.33,
    thickness: 0.002, transparent: true, alphaMap: dataTex, normalMap: normalTex,
    specularIntensity: 1.0, clearcoat: 1.0, clearcoatRoughness: 0.02, envMapIntensity: 3.0,
    polygonOffset: true, polygonOffsetFactor: -2, polygonOffsetUnits: -4, depthWrite: false });
  return { base, water };
}

function blankTexture() {          // a Texture (not a DataTexture): frames put bitmaps in it
  const c = document.createElement("canvas");
  c.width = c.height = 1;
  const t = new THREE.Texture(c);
  t.needsUpdate = true;
  return t;
}

async function loadBody(info) {
  const r = await fetch(`/mesh/${info.index}`);
  const p = parsePacked(await r.arrayBuffer());
  const h = p.header;
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(slice(p, h.position)), 3));
  g.setAttribute("normal", new THREE.BufferAttribute(new Float32Array(slice(p, h.normal)), 3));
  g.setAttribute("tangent", new THREE.BufferAttribute(new Float32Array(slice(p, h.tangent)), 4));
  g.setAttribute("uv", new THREE.BufferAttribute(new Float32Array(slice(p, h.uv)), 2));
  g.setIndex(new THREE.BufferAttribute(new Uint32Array(slice(p, h.indices)), 1));
  g.computeBoundingBox();
  g.computeBoundingSphere();
  const dataTex = blankTexture(), normalTex = blankTexture();
  const mats = bodyMaterials(info, dataTex, normalTex);
  const group = new THREE.Group();
  group.matrixAutoUpdate = false;
  const mesh = new THREE.Mesh(g, mats.base);
  const water = new THREE.Mesh(g, mats.water);
  mesh.userData.body = info.index;
  group.add(mesh, water);
  scene.add(group);
  return { info, group, mesh, water, mats, dataTex, normalTex, bitmaps: {}, override: null };
}

function fitCamera() {
  const box = new THREE.Box3();
  for (const b of state.bodies) {
    b.group.updateMatrixWorld(true);
    box.expandByObject(b.mesh);
  }
  if (box.isEmpty()) return;
  const c = box.getCenter(new THREE.Vector3()), s = box.getSize(new THREE.Vector3()).length();
  orbit.target.copy(c);
  camera.position.copy(c).add(new THREE.Vector3(0.75, 0.5, 1.0).multiplyScalar(s * 0.95));
  camera.near = s / 200; camera.far = s * 50;
  camera.updateProjectionMatrix();
  grid.position.y = box.min.y;
  grid.scale.setScalar(Math.max(s, 0.05) * 1.5 / 2);
}

// ------------------------------------------------------------------ frames
async function bitmapOf(p, span, flip) {
  const blob = new Blob([slice(p, span)], { type: "image/png" });
  return createImageBitmap(blob, { imageOrientation: flip ? "flipY" : "none" });
}

function setTexture(tex, bmp) {
  if (tex.image && tex.image.close) tex.image.close();
  tex.image = bmp;
  tex.flipY = false;             // the bitmap is flipped already: row 0 is v = 0
  tex.generateMipmaps = false;
  tex.minFilter = THREE.LinearFilter;
  tex.colorSpace = THREE.NoColorSpace;
  tex.needsUpdate = true;
}

let frameBusy = false, pendingFrame = null;
async function onFrame(buf, again = false) {
  if (frameBusy) { if (!again) pendingFrame = buf; return; }      // keep only the newest
  frameBusy = true;
  try {
    const p = parsePacked(buf);
    const h = p.header;
    for (let i = 0; i < h.bodies.length && i < state.bodies.length; i++) {
      const hb = h.bodies[i], b = state.bodies[i];
      const [nb, db] = await Promise.all([bitmapOf(p, hb.normal, true), bitmapOf(p, hb.data, true)]);
      setTexture(b.normalTex, nb);
      setTexture(b.dataTex, db);
      b.group.matrix.fromArray(hb.matrix);
      b.group.matrixWorldNeedsUpdate = true;
      b.heightScale = hb.height_scale;
      if (hb.points) {                 // a deforming body: its surface as it is now
        const g = b.mesh.geometry;
        g.attributes.position.array.set(new Float32Array(slice(p, hb.points)));
        g.attributes.normal.array.set(new Float32Array(slice(p, hb.normals)));
        g.attributes.position.needsUpdate = g.attributes.normal.needsUpdate = true;
        g.computeBoundingSphere();
      }
    }
    const air = new Float32Array(slice(p, h.air.data));
    const n = Math.min(h.air.count, AIR_MAX);
    for (let k = 0; k < n; k++) {
      const r = air[4 * k + 3] * 1.5;
      tmpM.makeScale(r, r, r).setPosition(air[4 * k], air[4 * k + 1], air[4 * k + 2]);
      airMesh.setMatrixAt(k, tmpM);
    }
    airMesh.count = n;
    airMesh.instanceMatrix.needsUpdate = true;
    if (!state.bodies.length) state.earlyFrame = buf;    // the bodies are still loading
    state.lastFrame = h;
    state.paused = h.paused;
    if (!again) state.frames += 1;
    showStats(h);
    updateFlat(false);
    invalidate();
  } finally {
    frameBusy = false;
    if (pendingFrame) { const b = pendingFrame; pendingFrame = null; onFrame(b); }
  }
}

let lastGuardNote = null;
function showStats(h) {
  const s = h.stats, c = s.counts, m = s.mass_g;
  const rows = [
    ["frame", s.frame], ["time", s.time.toFixed(2) + " s"],
    ["simulation", s.sim_fps ? s.sim_fps.toFixed(1) + " frames/s" : "-"],
    ["page draws", pageFps.toFixed(1) + " /s"],
    ["on surfaces", c.surface - c.trails], ["trails", c.trails], ["in the air", c.air],
    ["water on surfaces", (m.surface + m.trails).toFixed(4) + " g"],
    ["in the air", m.air.toFixed(4) + " g"], ["fell", m.lost.toFixed(4) + " g"],
    ["added", m.added.toFixed(4) + " g"],
  ];
  const g = s.guard || { scale: 1, note: null };
  if (g.scale < 1) rows.push(["pool guard", `rain and trails × ${g.scale}`]);
  if (g.note !== lastGuardNote) { if (g.note) note(g.note, "warning"); lastGuardNote = g.note; }
  $("stats").innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join("");
  $("pause").textContent = h.paused ? "resume" : "pause";
}

// ------------------------------------------------------------------ messages
function note(text, kind = "info", html = false) {
  const d = document.createElement("div");
  d.className = kind;
  if (html) d.innerHTML = text; else d.textContent = text;
  const box = $("messages");
  box.prepend(d);
  while (box.children.length > 8) box.lastChild.remove();
}

let ws = null, retry = 0;
function send(msg) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(typeof msg === "string" ? msg : JSON.stringify(msg));
}
state.send = send;

function onText(data) {
  const m = JSON.parse(data);
  state.messages.push(m);
  if (state.messages.length > 200) state.messages.shift();
  if (m.type === "hello") return onHello(m);
  if (m.type === "error") { state.errors.push(m.message); note(m.message, "error"); return; }
  if (m.type === "controls") { setControls(m.controls); (m.warnings || []).forEach((w) => note(w, "warning")); return; }
  if (m.type === "saved") {
    note(`saved ${m.what}: <a href="${m.url}" download>${m.name}</a>`, "info", true);
    const a = document.createElement("a");
    a.href = m.url; a.download = m.name; document.body.appendChild(a); a.click(); a.remove();
    return;
  }
  if (m.type === "dropped") { state.lastDrop = m; return; }
}

function connect() {
  ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { state.connected = true; state.connections += 1; retry = 0; $("status").textContent = "connected"; };
  ws.onmessage = (e) => (typeof e.data === "string" ? onText(e.data) : onFrame(e.data));
  ws.onclose = () => {
    state.connected = false;
    $("status").textContent = "disconnected: reconnecting…";
    setTimeout(connect, Math.min(5000, 250 * 2 ** retry++));
  };
}

let built = false;
async function onHello(h) {
  state.hello = h;
  $("scene-name").textContent = h.scene;
  if (!built) buildControls(h);
  setControls(h.controls);
  if (built) return;                   // a reconnect: the page is built already
  built = true;
  const sel = $("tex-body");
  sel.innerHTML = h.bodies.map((b) => `<option value="${b.index}">${b.name}</option>`).join("");
  $("tex-name").innerHTML = ["(none)", ...h.textures.live, ...h.textures.baked]
    .map((n) => `<option>${n}</option>`).join("");
  state.bodies = await Promise.all(h.bodies.map(loadBody));
  if (state.lastFrame) for (let i = 0; i < state.bodies.length; i++)
    state.bodies[i].group.matrix.fromArray(state.lastFrame.bodies[i].matrix);
  fitCamera();
  state.ready = true;
  invalidate();
  if (state.earlyFrame) { const b = state.earlyFrame; state.earlyFrame = null; onFrame(b, true); }
}

// ------------------------------------------------------------------ controls
const SLIDERS = [
  // key, label, element index (vectors), min, max, step
  ["rain", "rain mm/h", null, 0, 200, 1],
  ["wind", "wind x m/s", 0, -20, 20, 0.5], ["wind", "wind y m/s", 1, -20, 20, 0.5],
  ["wind", "wind z m/s", 2, -20, 20, 0.5],
  ["tilt", "tilt x°", 0, -90, 90, 1], ["tilt", "tilt z°", 1, -90, 90, 1],
  ["spin", "spin rad/s", null, -10, 10, 0.1],
  ["mu_kinetic", "friction μk", null, 0, 1, 0.01],
  ["contact_angle", "contact θ°", null, 1, 170, 1],
  ["advancing_angle", "advancing°", null, 1, 170, 1],
  ["receding_angle", "receding°", null, 1, 170, 1],
  ["trail_subdivision", "trail n", null, 0, 6, 1],
  ["bridge_radius", "bridge px", null, 0, 32, 0.5],
];
const inputs = [];
function buildControls(h) {
  const box = $("controls");
  for (const [key, label, idx, lo, hi, step] of SLIDERS) {
    const row = document.createElement("label");
    row.className = "row";
    const id = `ctl-${key}${idx === null ? "" : "-" + idx}`;
    row.innerHTML = `<span>${label}</span><input type="range" id="${id}" min="${lo}" max="${hi}" step="${step}"><output></output>`;
    box.appendChild(row);
    const input = row.querySelector("input"), out = row.querySelector("output");
    input.addEventListener("input", () => { out.textContent = input.value; });
    input.addEventListener("change", () => {
      let value = Number(input.value);
      if (idx !== null) {
        const cur = [...(state.hello.controls[key])];
        cur[idx] = value;
        value = cur;
      }
      send({ type: "set", key, value });
    });
    inputs.push({ key, idx, input, out });
  }
}
function setControls(c) {
  if (state.hello) state.hello.controls = c;
  for (const { key, idx, input, out } of inputs) {
    const v = idx === null ? c[key] : c[key][idx];
    if (document.activeElement !== input) input.value = v;
    out.textContent = String(Math.round(Number(v) * 100) / 100);
  }
}

$("pause").onclick = () => send({ type: state.paused ? "resume" : "pause" });
$("step").onclick = () => send({ type: "step" });
$("reset").onclick = () => send({ type: "reset" });
$("save-maps").onclick = () => send({ type: "save_maps" });
$("save-scene").onclick = () => send({ type: "save_scene" });
window.addEventListener("keydown", (e) => {
  if (e.code === "Space" && e.target === document.body) { e.preventDefault(); $("pause").click(); }
});

// ------------------------------------------------------------------ picking
const ray = new THREE.Raycaster();
function pick(clientX, clientY) {
  const r = renderer.domElement.getBoundingClientRect();
  const ndc = new THREE.Vector2(((clientX - r.left) / r.width) * 2 - 1,
    -((clientY - r.top) / r.height) * 2 + 1);
  ray.setFromCamera(ndc, camera);
  const hits = ray.intersectObjects(state.bodies.map((b) => b.mesh), false);
  if (!hits.length) return null;
  const h = hits[0];
  return { body: h.object.userData.body, uv: [h.uv.x, h.uv.y], point: h.point.toArray(),
    x: clientX, y: clientY };
}
state.pick = pick;
state.project = (p) => {                 // world point -> client pixel (for the tests)
  const v = new THREE.Vector3(...p).project(camera);
  const r = renderer.domElement.getBoundingClientRect();
  return [r.left + (v.x + 1) / 2 * r.width, r.top + (1 - v.y) / 2 * r.height];
};
let down = null;
renderer.domElement.addEventListener("pointerdown", (e) => { down = [e.clientX, e.clientY]; });
renderer.domElement.addEventListener("pointerup", (e) => {
  if (!down || Math.hypot(e.clientX - down[0], e.clientY - down[1]) > 4) return;   // a drag
  const hit = pick(e.clientX, e.clientY);
  state.lastPick = hit;
  if (hit) send({ type: "drop", body: hit.body, uv: hit.uv });
});

// ------------------------------------------------------------------ texture panel
const flat = $("tex-flat"), fctx = flat.getContext("2d");
const channel = { wetness: 0, coverage: 1, height: 2 };
let bakedImg = null, bakedKey = "";
const showMat = new THREE.ShaderMaterial({
  uniforms: { tex: { value: null }, ch: { value: -1 } },
  vertexShader: "varying vec2 vUv; void main(){ vUv = uv; gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0); }",
  fragmentShader: "uniform sampler2D tex; uniform int ch; varying vec2 vUv; void main(){ vec4 c = texture2D(tex, vUv); gl_FragColor = ch < 0 ? vec4(c.rgb, 1.0) : vec4(vec3(c[ch]), 1.0); }",
});

async function updateFlat(force) {
  const name = $("tex-name").value, bi = Number($("tex-body").value || 0);
  const b = state.bodies[bi];
  if (!b) return;
  const onModel = $("tex-on-model").checked && name !== "(none)";
  if (name === "(none)") { fctx.clearRect(0, 0, 256, 256); }
  else if (name in channel || name === "normal") {
    const bmp = name === "normal" ? b.normalTex.image : b.dataTex.image;
    if (bmp && bmp.width) {
      fctx.save(); fctx.translate(0, 256); fctx.scale(1, -1);   // bitmap row 0 is v = 0
      fctx.drawImage(bmp, 0, 0, 256, 256); fctx.restore();
      if (name in channel) {
        const img = fctx.getImageData(0, 0, 256, 256), d = img.data, k = channel[name];
        for (let i = 0; i < d.length; i += 4) { const v = d[i + k]; d[i] = d[i + 1] = d[i + 2] = v; }
        fctx.putImageData(img, 0, 0);
      }
    }
    showMat.uniforms.tex.value = name === "normal" ? b.normalTex : b.dataTex;
    showMat.uniforms.ch.value = name === "normal" ? -1 : channel[name];
  } else if (force || bakedKey !== `${bi}/${name}`) {
    bakedKey = `${bi}/${name}`;
    const tex = await new THREE.TextureLoader().loadAsync(`/texture/${bi}/${name}.png?t=${Date.now()}`);
    tex.colorSpace = THREE.NoColorSpace;
    bakedImg = tex;
    fctx.drawImage(tex.image, 0, 0, 256, 256);
    showMat.uniforms.tex.value = tex;
    showMat.uniforms.ch.value = -1;
  }
  for (const bb of state.bodies) {
    const use = onModel && bb === b;
    bb.mesh.material = use ? showMat : bb.mats.base;
    bb.water.visible = !use;
  }
  invalidate();
}
$("tex-name").onchange = () => updateFlat(true);
$("tex-body").onchange = () => updateFlat(true);
$("tex-on-model").onchange = () => updateFlat(false);

// ------------------------------------------------------------------ loop
let pageFps = 0, lastT = performance.now();
function loop(t) {
  requestAnimationFrame(loop);
  orbit.update();                      // (dispatches "change" while the camera moves)
  if (!dirty) return;
  dirty = false;
  const dt = (t - lastT) / 1000; lastT = t;      // draws a second (the page draws on change)
  if (dt > 0) pageFps = pageFps ? 0.9 * pageFps + 0.1 / dt : 1 / dt;
  renderer.render(scene, camera);
  state.rendered += 1;
  state.drawn = state.frames;          // the newest frame that is on the screen
}
requestAnimationFrame(loop);
connect();
