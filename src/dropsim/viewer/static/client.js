// `dropsim view --client`: the scene simulated in this page on WebGPU (the browser package,
// dropsim-web) and drawn with three.js: the body, its droplets as an instanced mesh (a cap's
// contact radius from each drop's mass), the air drops as small spheres, read back from the
// simulation's device each frame. window.dropsimClient says how it goes (for tests and tools).

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import * as D from "dropsim-web";

const state = window.dropsimClient = { ready: false, frames: 0, steps: 0, drops: 0, mode: "",
  errors: [], sim: null };
const $ = (id) => document.getElementById(id);
const say = (text) => { $("messages").textContent = text; };

function fail(text) {
  if (state.errors[state.errors.length - 1] !== text) state.errors.push(text);
  if (state.errors.length > 20) state.errors.shift();
  say(text);
}

async function main() {
  if (!navigator.gpu) {
    state.mode = "none";
    $("mode").textContent = "This browser has no WebGPU: run `dropsim view` without --client " +
      "(the server mode) to simulate on this machine and watch here.";
    return;
  }
  const scene = await (await fetch("/scene.json")).json();
  $("scene-name").textContent = scene.name;
  $("notes").textContent = (scene.notes || []).join("; ");
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  // the simulation's device; the drops reach the renderer through a readback each frame
  const adapter = await navigator.gpu.requestAdapter({ powerPreference: "high-performance" });
  if (!adapter) {
    state.mode = "none";
    $("mode").textContent = "WebGPU gave no adapter here: run `dropsim view` without --client " +
      "(the server mode)";
    return;
  }
  const device = await adapter.requestDevice();
  device.lost.then((info) => { state.lost = true; fail(`WebGPU device lost: ${info.message} (${info.reason})`); });
  device.addEventListener("uncapturederror", (e) => fail(`WebGPU: ${e.error.message}`));
  const adapterInfo = adapter.info;
  state.mode = "page";
  $("mode").textContent = "mode: simulated in this page (WebGPU" +
    (adapterInfo && (adapterInfo.description || adapterInfo.vendor) ? `: ${adapterInfo.description || adapterInfo.vendor}` : "") + ")";
  const body = await D.loadBody("/body.web.glb");
  const opts = { device, capacity: scene.capacity, dt: scene.dt, maxStepsPerFrame: scene.maxStepsPerFrame,
    seed: scene.seed, water: scene.water, material: scene.material, surface: scene.surface,
    environment: scene.environment, rain: scene.rain, rotate: scene.rotate,
    translate: scene.translate, angular_velocity: scene.angular_velocity,
    keyframes: scene.keyframes, velocity: scene.velocity };
  // (a heated zone, a flow texture and wipers of the scene's body, as the scene file gives
  // them)
  const textured = (s) => {
    if (scene.heat) s.setHeat(scene.heat.rows, scene.heat.rate);
    if (scene.flow) s.setFlow(scene.flow);
    for (const w of scene.wipers || []) s.addWiper(w);
    for (const e of scene.sources || []) s.addEmitter(e);
    return s;
  };
  let sim = state.sim = textured(await D.createSimulation(body, opts));

  const view = $("view");
  renderer.setSize(view.clientWidth || 800, view.clientHeight || 600);
  view.appendChild(renderer.domElement);
  const world = new THREE.Scene();
  world.background = new THREE.Color(0x1b1f24);
  world.add(new THREE.HemisphereLight(0xffffff, 0x223344, 1.2));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(1, 2, 1.5);
  world.add(sun);
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(body.mesh.position, 3));
  g.setAttribute("normal", new THREE.BufferAttribute(body.mesh.normal, 3));
  g.setAttribute("uv", new THREE.BufferAttribute(body.mesh.uv, 2));
  g.setIndex(new THREE.BufferAttribute(body.mesh.index, 1));
  g.computeBoundingSphere();
  // the maps the page draws (height -> normals, wetness): the model's normal map and a
  // darker, bluer colour where water is or has been (the wetness: at least the coverage,
  // with the wet streaks of the drops that ran, fading with wetness_half_life)
  const R = body.info.resolution;
  const normalData = new Uint8Array(R * R * 4).fill(255);
  const wetData = new Uint8Array(R * R * 4).fill(255);
  for (let k = 0; k < R * R; k++) normalData.set([128, 128, 255, 255], 4 * k);
  const normalTex = new THREE.DataTexture(normalData, R, R, THREE.RGBAFormat);
  const wetTex = new THREE.DataTexture(wetData, R, R, THREE.RGBAFormat);
  for (const t of [normalTex, wetTex]) {
    t.magFilter = THREE.LinearFilter;
    t.minFilter = THREE.LinearFilter;
    t.needsUpdate = true;
  }
  wetTex.colorSpace = THREE.SRGBColorSpace;
  const model = new THREE.Mesh(g, new THREE.MeshStandardMaterial({ color: 0xb8a99a, roughness: 0.7,
    map: wetTex, normalMap: normalTex }));
  world.add(model);
  state.maps = 0;
  const water = new THREE.MeshStandardMaterial({ color: 0x9fc6ff, roughness: 0.05, metalness: 0.0,
    transparent: true, opacity: 0.85 });
  const drops = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 12, 8), water, scene.capacity);
  drops.count = 0;
  drops.frustumCulled = false;
  world.add(drops);
  const bs = g.boundingSphere;
  const camera = new THREE.PerspectiveCamera(40, (view.clientWidth || 800) / (view.clientHeight || 600),
    bs.radius * 0.01, bs.radius * 50);
  camera.position.set(bs.center.x + bs.radius * 1.6, bs.center.y + bs.radius * 1.2, bs.center.z + bs.radius * 2.4);
  const orbit = new OrbitControls(camera, renderer.domElement);
  orbit.target.copy(bs.center);
  orbit.update();

  // controls: each one a sim.set or a rain change; a bad value is said, the run goes on
  const controls = [
    ["rain (mm/h)", 0, 200, 1, (scene.rain[0] && scene.rain[0].intensity) || 0, (v) => {
      sim.clearRain();
      const base = scene.rain[0] || { height: bs.center.y + bs.radius * 3, size: [bs.radius * 2.2, bs.radius * 2.2], center: [bs.center.x, bs.center.z] };
      if (v > 0) sim.addRain({ ...base, intensity: v });
    }],
    ["wind x (m/s)", -20, 20, 0.5, scene.environment.wind[0], (v) => sim.set("environment.wind", [v, scene.environment.wind[1], scene.environment.wind[2]])],
    ["tilt x (deg)", -90, 90, 1, 0, (v) => sim.set("tilt", [v, sim.tilt[1]])],
    ["tilt z (deg)", -90, 90, 1, 0, (v) => sim.set("tilt", [sim.tilt[0], v])],
    ["spin y (rad/s)", -20, 20, 0.5, 0, (v) => sim.set("angular_velocity", [0, v, 0])],
    ["contact angle (deg)", 1, 170, 1, scene.material.contact_angle, (v) => sim.set("material.contact_angle", v)],
  ];
  for (const [label, lo, hi, step, value, apply] of controls) {
    const row = document.createElement("label");
    row.textContent = label + " ";
    const input = document.createElement("input");
    Object.assign(input, { type: "range", min: lo, max: hi, step, value });
    input.dataset.control = label;
    input.addEventListener("input", () => {
      try { apply(parseFloat(input.value)); say(""); } catch (e) { fail(e.message); }
    });
    row.appendChild(input);
    $("controls").appendChild(row);
  }
  let paused = false;
  $("pause").onclick = () => { paused = !paused; $("pause").textContent = paused ? "resume" : "pause"; };
  $("reset").onclick = async () => { sim = state.sim = textured(await D.createSimulation(body, opts)); };

  const m4 = new THREE.Matrix4(), q = new THREE.Quaternion(), pos = new THREE.Vector3(), scl = new THREE.Vector3();
  const Rw = new THREE.Matrix4();
  let reading = false, last = performance.now();
  async function drawMaps() {
    const maps = await sim.readMaps();
    const N = maps.normal, C = maps.wetness;
    for (let t = 0; t < R * R; t++) {
      normalData[4 * t] = Math.round(127.5 + 127.5 * N[3 * t]);
      normalData[4 * t + 1] = Math.round(127.5 + 127.5 * N[3 * t + 1]);
      normalData[4 * t + 2] = Math.round(127.5 + 127.5 * N[3 * t + 2]);
      const w = Math.round(255 - 150 * Math.min(C[t], 1));
      wetData[4 * t] = w;
      wetData[4 * t + 1] = w;
      wetData[4 * t + 2] = Math.min(255, w + 40 * Math.min(C[t], 1));
    }
    normalTex.needsUpdate = true;
    wetTex.needsUpdate = true;
    state.maps += 1;
  }
  async function readBack() {
    reading = true;
    try {
      const d = await sim.readDroplets();
      const f = sim.frame(), R = f.R, o = f.origin;      // (a keyframed or moving body's too)
      Rw.set(R[0], R[1], R[2], o[0], R[3], R[4], R[5], o[1], R[6], R[7], R[8], o[2], 0, 0, 0, 1);
      model.matrix.copy(Rw);
      model.matrixAutoUpdate = false;
      const th = (sim.material.contact_angle * Math.PI) / 180;
      const cap = (Math.PI * (2 - 3 * Math.cos(th) + Math.cos(th) ** 3)) / 3;
      let k = 0;
      for (let s = 0; s < d.n; s++) {
        if (d.phase[s] === D.PHASE.FREE) continue;
        const vol = d.mass[s] / sim.water.density;
        let r;
        if (d.phase[s] === D.PHASE.SURFACE) {
          r = Math.cbrt(vol / cap) * Math.sin(th);             // the cap's contact radius
          pos.set(...d.position[s]).applyMatrix4(Rw);
        } else {
          r = Math.cbrt((3 * vol) / (4 * Math.PI));
          pos.set(...d.position[s]);
        }
        scl.set(r, r * 0.6, r);
        m4.compose(pos, q, scl);
        drops.setMatrixAt(k++, m4);
      }
      drops.count = k;
      drops.instanceMatrix.needsUpdate = true;
      state.drops = k;
      state.reads = (state.reads || 0) + 1;
      if (state.reads % 5 === 1) await drawMaps();      // (the maps: every fifth readback)
    } catch (e) {
      fail(String(e.message || e));
    }
    reading = false;
  }
  state.ready = true;
  renderer.setAnimationLoop(() => {
    const now = performance.now();
    const dt = Math.min((now - last) / 1000, 0.25);
    last = now;
    if (!paused) {
      try { state.steps += sim.advance(dt); } catch (e) { fail(e.message); }
    }
    if (!reading && !state.lost) readBack();
    renderer.render(world, camera);
    state.frames += 1;
    $("status").textContent = `t ${sim.time.toFixed(2)} s, ${state.drops} drops, ${state.frames} frames`;
  });
}

main().catch((e) => fail(String((e && e.message) || e)));
