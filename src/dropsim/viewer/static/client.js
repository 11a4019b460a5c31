// `dropsim view --client`: the scene simulated in this page on WebGPU (the browser package,
// dropsim-web) and drawn by three.js's WebGPURenderer on the simulation's own device, with
// nothing read back to draw: each body wears its maps as textures (dropsim-web/three's
// wetMaterial: the drops' normal map, wet roughness and colour), its droplets are domes and
// the air drops spheres placed on the GPU from the drops texture (surfaceDrops, airDrops).
// window.dropsimClient says how it goes (for tests and tools).

import * as THREE from "three/webgpu";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import * as D from "dropsim-web";
import { airDrops, bodyGeometry, surfaceDrops, wetMaterial } from "dropsim-web/three";

const state = window.dropsimClient = { ready: false, frames: 0, steps: 0, drops: 0, mode: "",
  errors: [], sim: null };
const $ = (id) => document.getElementById(id);
const say = (text) => { $("messages").textContent = text; };

function fail(text) {
  if (state.errors[state.errors.length - 1] !== text) state.errors.push(text);
  if (state.errors.length > 20) state.errors.shift();
  say(text);
}

/** The body's frame (sim.frame(): R row-major, origin) as a three.js matrix, into ``m``. */
function frameMatrix(f, m) {
  const R = f.R, o = f.origin;
  return m.set(R[0], R[1], R[2], o[0], R[3], R[4], R[5], o[1], R[6], R[7], R[8], o[2], 0, 0, 0, 1);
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
  // the simulation's device, which the renderer draws on too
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
  // every body of the scene, each placed, moving and wetting as the scene file says
  const entries = scene.bodies || [{ url: "/body.web.glb" }];
  const files = [];
  for (const e of entries) files.push(await D.loadBody(e.url));
  const body = files[0];
  const pick = (e) => Object.fromEntries(["rotate", "translate", "angular_velocity", "keyframes",
    "velocity", "material"].filter((k) => e[k] !== undefined).map((k) => [k, e[k]]));
  const opts = { device, capacity: scene.capacity, dt: scene.dt, maxStepsPerFrame: scene.maxStepsPerFrame,
    seed: scene.seed, water: scene.water, surface: scene.surface,
    environment: scene.environment, rain: scene.rain,
    bodies: scene.bodies ? scene.bodies.map(pick) : [pick(scene)] };
  // (each body's heated zone and flow texture, the wipers and emitters on their bodies, as the
  // scene file gives them)
  const textured = (s) => {
    entries.forEach((e, k) => {
      if (e.heat) s.setHeat(e.heat.rows, e.heat.rate, k);
      if (e.flow) s.setFlow(e.flow, k);
    });
    for (const w of scene.wipers || []) s.addWiper(w);
    for (const e of scene.sources || []) s.addEmitter(e);
    return s;
  };
  // a deforming body's motion, sampled by the server (the atlas's vertices frame by frame),
  // linear between samples, to the file's vertices
  const motions = [];
  for (const [k, e] of entries.entries()) {
    if (!e.deform) continue;
    const raw = new Float32Array(await (await fetch(e.deform.url)).arrayBuffer());
    const T = e.deform.times, V = e.deform.vertices, n = T.length, end = T[n - 1];
    const t2 = files[k].tables.deform_vertex, map = new Int32Array(t2.buffer, t2.byteOffset, t2.length);
    const out = new Float64Array(3 * map.length);
    motions.push([k, (t) => {
      let u = e.deform.loop ? ((t % end) + end) % end : Math.min(Math.max(t, 0), end);
      let i = 0;
      while (i + 2 < n && T[i + 1] <= u) i += 1;
      const w = Math.min(Math.max((u - T[i]) / (T[i + 1] - T[i]), 0), 1);
      const a = 3 * V * i, b = 3 * V * (i + 1);
      map.forEach((v, j) => {
        for (let c = 0; c < 3; c++) out[3 * j + c] = (1 - w) * raw[a + 3 * v + c] + w * raw[b + 3 * v + c];
      });
      return out;
    }]);
  }
  state.deforming = motions.length;
  const deformed = (s) => {
    for (const [k, fn] of motions) s.setDeformation(fn, k);
    return s;
  };
  let sim = state.sim = deformed(textured(await D.createSimulation(files, opts)));

  const view = $("view");
  // (no multisampling on a CPU adapter, SwiftShader's: it costs a quarter of the frame rate)
  const cpu = Boolean(adapterInfo && (adapterInfo.isFallbackAdapter ||
    /swiftshader|llvmpipe|lavapipe/i.test(`${adapterInfo.vendor} ${adapterInfo.architecture} ${adapterInfo.description}`)));
  state.antialias = !cpu;
  const renderer = new THREE.WebGPURenderer({ device, antialias: !cpu });
  renderer.setSize(view.clientWidth || 800, view.clientHeight || 600);
  await renderer.init();
  view.appendChild(renderer.domElement);
  const world = new THREE.Scene();
  world.background = new THREE.Color(0x1b1f24);
  world.add(new THREE.HemisphereLight(0xffffff, 0x223344, 1.2));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(1, 2, 1.5);
  world.add(sun);
  const g = bodyGeometry(body);
  // the maps the page draws (height -> normals, wetness) as each model's textures, and the
  // droplets' meshes: made again for a new simulation (reset)
  const models = files.map((f, k) => {
    const m = new THREE.Mesh(k === 0 ? g : bodyGeometry(f));
    m.matrixAutoUpdate = false;
    world.add(m);
    return m;
  });
  state.models = models.length;
  state.maps = 0;
  let drawn = null;
  const dress = (s) => {
    if (drawn) {
      world.remove(drawn.air, drawn.surface);
      for (const m of [drawn.air, drawn.surface]) { m.geometry.dispose(); m.material.dispose(); }
      for (const m of models) m.material.dispose();
    }
    models.forEach((m, k) => {
      const glass = entries[k].look === "glass";   // (the scene file's look: see through it)
      m.material = wetMaterial(s, glass ? { color: 0xdde8ee, roughness: 0.1, darkening: 0.1, body: k }
        : { color: 0xb8a99a, roughness: 0.7, body: k });
      if (glass) Object.assign(m.material, { transparent: true, opacity: 0.35, depthWrite: false });
      m.material.side = THREE.DoubleSide;       // (a pane seen from behind, too)
    });
    drawn = { air: airDrops(s), surface: surfaceDrops(s) };
    world.add(drawn.air, drawn.surface);
  };
  dress(sim);
  // the wipers' blades (and their arms from the pivot), in their body's frame: moved each frame
  const rubber = new THREE.MeshStandardNodeMaterial({ color: 0x202326, roughness: 0.6 });
  const up = new THREE.Vector3(0, 1, 0), dir = new THREE.Vector3();
  const blades = (scene.wipers || []).map((w) => {
    const thick = Math.max(0.002, 0.015 * w.blade);
    const blade = new THREE.Mesh(new THREE.CylinderGeometry(thick, thick, 1, 8), rubber);
    const arm = new THREE.Mesh(new THREE.CylinderGeometry(0.6 * thick, 0.6 * thick, 1, 6), rubber);
    models[w.body || 0].add(blade, arm);
    return { blade, arm, pivot: new THREE.Vector3(...w.pivot) };
  });
  const span = (m, a, b) => {         // a unit cylinder stretched from a to b
    dir.subVectors(b, a);
    m.position.addVectors(a, b).multiplyScalar(0.5);
    m.scale.set(1, Math.max(dir.length(), 1e-6), 1);
    m.quaternion.setFromUnitVectors(up, dir.normalize());
  };
  const inner = new THREE.Vector3(), outer = new THREE.Vector3();
  const drawBlades = () => {
    sim.wiperBlades().forEach((b, k) => {
      if (!blades[k]) return;
      inner.set(...b.inner);
      outer.set(...b.outer);
      span(blades[k].blade, inner, outer);
      span(blades[k].arm, blades[k].pivot, inner);
    });
  };
  state.blades = blades.length;
  const bs = g.boundingSphere;
  const camera = new THREE.PerspectiveCamera(40, (view.clientWidth || 800) / (view.clientHeight || 600),
    bs.radius * 0.01, bs.radius * 50);
  // (looking at the first body where its frame puts it at the start: rotated, moved)
  const M0 = frameMatrix(sim.frame(0), new THREE.Matrix4());
  const c0 = bs.center.clone().applyMatrix4(M0);
  // (from the side a pane faces, where its normals agree; a closed body from a diagonal)
  const mean = new THREE.Vector3();
  const Nv = body.mesh.normal;
  for (let k = 0; k < Nv.length; k += 3) mean.x += Nv[k], mean.y += Nv[k + 1], mean.z += Nv[k + 2];
  mean.divideScalar(Math.max(1, Nv.length / 3)).applyMatrix3(new THREE.Matrix3().setFromMatrix4(M0));
  const look = mean.length() > 0.5 ? mean.normalize().add(new THREE.Vector3(0, 0.3, 0)).normalize()
    : new THREE.Vector3(1.6, 1.2, 2.4).normalize();
  camera.position.copy(c0).addScaledVector(look, bs.radius * 3.1);
  const orbit = new OrbitControls(camera, renderer.domElement);
  orbit.target.copy(c0);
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
  $("reset").onclick = async () => {
    sim = state.sim = deformed(textured(await D.createSimulation(files, opts)));
    dress(sim);
  };

  // each frame: the steps, the body's frame (a keyframed or moving body's too), the maps and
  // the drops' textures painted when the GPU has done the last paint (so a slow GPU paints
  // less often instead of falling behind), the counts read now and then
  let painting = false, counting = false, last = performance.now();
  const moved = new THREE.Vector3();
  const seen = new THREE.Vector3(...sim.frame(0).origin);
  state.ready = true;
  renderer.setAnimationLoop(() => {
    const now = performance.now();
    const dt = Math.min((now - last) / 1000, 0.25);
    last = now;
    if (!paused) {
      try { state.steps += sim.advance(dt); } catch (e) { fail(e.message); }
    }
    models.forEach((m, k) => {
      frameMatrix(sim.frame(sim.time, k), m.matrix);
      m.matrixWorldNeedsUpdate = true;
    });
    for (const [k, fn] of motions) {     // (a deforming body drawn in its shape now)
      const g = models[k].geometry;
      g.attributes.position.array.set(fn(sim.time));
      g.attributes.position.needsUpdate = true;
      g.computeVertexNormals();
      g.computeBoundingSphere();
    }
    const o = sim.frame().origin;
    drawBlades();
    // (a body that travels, a car's windshield: the camera goes with it)
    moved.set(o[0] - seen.x, o[1] - seen.y, o[2] - seen.z);
    if (moved.lengthSq() > 0) {
      camera.position.add(moved);
      orbit.target.add(moved);
      orbit.update();
      seen.set(o[0], o[1], o[2]);
    }
    if (!painting && !state.lost) {
      try {
        sim.paint();
        state.maps += 1;
        painting = true;
        device.queue.onSubmittedWorkDone().then(() => { painting = false; });
      } catch (e) { fail(e.message); }
    }
    if (!counting && !state.lost && state.frames % 10 === 0) {
      counting = true;
      const s = sim;
      s.massBudget().then((b) => {
        if (s === sim) state.drops = b.surface_count + b.air_count;
      }).catch((e) => fail(String(e.message || e))).finally(() => { counting = false; });
    }
    renderer.render(world, camera);
    state.frames += 1;
    $("status").textContent = `t ${sim.time.toFixed(2)} s, ${state.drops} drops, ${state.frames} frames`;
  });
}

main().catch((e) => fail(String((e && e.message) || e)));
