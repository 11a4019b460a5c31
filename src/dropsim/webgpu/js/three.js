// dropsim-web/three: the page's droplets in a three.js scene drawn by WebGPURenderer on the
// simulation's own device, with no copy through the CPU. The maps (Simulation.textures)
// become three.js textures (ExternalTexture) that a node material samples: the normal map,
// roughness and colour from the coverage and the wetness; the air droplets an instanced
// mesh whose vertex stage reads their positions from the drops texture.
//
//   import { WebGPURenderer } from "three/webgpu";
//   import { createSimulation, loadBody } from "dropsim-web";
//   import { wetMaterial, airDrops } from "dropsim-web/three";
//   const sim = await createSimulation(await loadBody(url), { rain: [...] });
//   const renderer = new WebGPURenderer({ device: sim.device });   // the same device
//   await renderer.init();
//   mesh.material = wetMaterial(sim, { color: 0xb8a99a });
//   scene.add(airDrops(sim));
//   renderer.setAnimationLoop((now) => { sim.advance(dt); sim.paint(); renderer.render(scene, camera); });
//
// three.js (0.187 on, with ExternalTexture) is the page's: this module imports "three/webgpu"
// and "three/tsl" as a bundler or an import map resolves them.

import {
  BufferAttribute, BufferGeometry, Color, ExternalTexture, FloatType, IcosahedronGeometry,
  InstancedBufferGeometry, Mesh, MeshStandardNodeMaterial, NearestFilter, Vector2,
} from "three/webgpu";
import {
  abs, clamp, cross, float, instanceIndex, int, ivec2, max, mix, normalize, normalLocal,
  positionLocal, texture, textureLoad, transformNormalToView, uniform, uv, vec3,
} from "three/tsl";

import { DropsimError } from "./dropsim.js";

const cache = new WeakMap();
const placing = new WeakMap();        // material -> the drops mesh whose instances it places

/** The body's mesh (loadBody's body.mesh) as a three.js BufferGeometry: position, normal,
 * the atlas's uv (the maps' coordinates) and the index, its bounding sphere computed (the
 * same mesh a glTF loader reads from NAME.web.glb). */
export function bodyGeometry(body) {
  if (!body || !body.mesh || !body.mesh.position) {
    throw new DropsimError("bodyGeometry: give a body from loadBody(URL of NAME.web.glb)");
  }
  const g = new BufferGeometry();
  // (copies: a user may move the vertices, a deforming body's, without changing the body)
  for (const [k, n] of [["position", 3], ["normal", 3], ["uv", 2]]) {
    g.setAttribute(k, new BufferAttribute(body.mesh[k].slice(), n));
  }
  g.setIndex(new BufferAttribute(body.mesh.index.slice(), 1));
  g.computeBoundingSphere();
  return g;
}

/** The simulation's textures (Simulation.textures) of body ``body`` (its index or name;
 * default the first) as three.js textures, one set a body: normal (its tangent-space normal
 * map), surface (its coverage, height in mm, wetness), drops and normals (every body's
 * droplets: position and radius, read with textureLoad; the same textures for each body). */
export function dropletTextures(sim, body = 0) {
  if (!sim || typeof sim.textures !== "function") {
    throw new DropsimError("dropletTextures: give a Simulation from createSimulation()");
  }
  const index = sim.part(body, "dropletTextures body").index;
  let bySim = cache.get(sim);
  if (!bySim) cache.set(sim, (bySim = new Map()));
  let t = bySim.get(index);
  if (t) return t;
  const gpu = sim.textures(index);
  const first = index === 0 ? null : dropletTextures(sim, 0);
  const wrap = (g, float32 = false) => {
    const x = new ExternalTexture(g);
    x.image = { width: g.width, height: g.height };
    if (float32) {                 // (rgba32float: sampled as unfilterable, never filtered)
      x.type = FloatType;
      x.magFilter = x.minFilter = NearestFilter;
    }
    x.generateMipmaps = false;
    x.flipY = false;
    return x;
  };
  // (one three.js texture of the drops for every body)
  t = Object.freeze({ normal: wrap(gpu.normal), surface: wrap(gpu.surface),
    drops: first ? first.drops : wrap(gpu.drops, true),
    normals: first ? first.normals : wrap(gpu.normals, true),
    resolution: gpu.resolution, width: gpu.width, height: gpu.height, body: index });
  bySim.set(index, t);
  return t;
}

const MATERIAL_KEYS = ["color", "roughness", "wetRoughness", "darkening", "normalScale",
  "metalness", "body"];

function check(name, opts, keys) {
  if (opts === null || typeof opts !== "object" || Array.isArray(opts)) {
    throw new DropsimError(`${name}: give its options as an object`);
  }
  for (const k of Object.keys(opts)) {
    if (!keys.includes(k)) {
      throw new DropsimError(`${name}: unknown option '${k}'; it takes ${keys.join(", ")}`);
    }
  }
}

function unit(name, key, x) {
  if (typeof x !== "number" || !Number.isFinite(x) || x < 0 || x > 1) {
    throw new DropsimError(`${name}: ${key}=${x} must be a number in [0, 1]`);
  }
  return x;
}

/** A MeshStandardNodeMaterial for a body of the simulation (``body``: its index or name,
 * default the first; a mesh with that body file's uv, bodyGeometry(sim.bodies[k])):
 * its normal map is the droplets' (normalScale, default 1), its roughness goes from
 * ``roughness`` (dry, default 0.7) to ``wetRoughness`` (default 0.05) with the coverage or
 * the wetness, whichever is higher, and its colour (``color``, default 0xb8a99a) darkens by
 * ``darkening`` (default 0.35, the fraction a soaked surface loses) with the wetness.
 * ``material.userData.dropsim`` holds the uniforms, to change them live. */
export function wetMaterial(sim, opts = {}) {
  check("wetMaterial", opts, MATERIAL_KEYS);
  const o = { color: 0xb8a99a, roughness: 0.7, wetRoughness: 0.05, darkening: 0.35,
    normalScale: 1, metalness: 0, ...opts };
  for (const k of ["roughness", "wetRoughness", "darkening", "metalness"]) unit("wetMaterial", k, o[k]);
  if (typeof o.normalScale !== "number" || !Number.isFinite(o.normalScale)) {
    throw new DropsimError(`wetMaterial: normalScale=${o.normalScale} must be a finite number`);
  }
  const t = dropletTextures(sim, o.body ?? 0);
  const m = new MeshStandardNodeMaterial({ metalness: o.metalness });
  m.normalMap = t.normal;
  m.normalScale = new Vector2(o.normalScale, o.normalScale);
  const u = { color: uniform(new Color(o.color)), roughness: uniform(o.roughness),
    wetRoughness: uniform(o.wetRoughness), darkening: uniform(o.darkening) };
  const s = texture(t.surface, uv());
  const wet = clamp(max(s.x, s.z), 0, 1);
  m.colorNode = u.color.mul(float(1).sub(u.darkening.mul(clamp(s.z, 0, 1))));
  m.roughnessNode = mix(u.roughness, u.wetRoughness, wet);
  m.userData.dropsim = u;
  return m;
}

/** This instance's texel of the drops texture (or of another of its size). */
function dropAt(t, tex = t.drops) {
  const i = int(instanceIndex), w = int(t.width);
  return textureLoad(tex, ivec2(i.mod(w), i.div(w)));
}

/** An instanced mesh of ``geometry`` drawn one instance a slot up to sim.drawnSlots. */
function instanced(sim, t, geometry, m, name) {
  if (!m.isNodeMaterial) {
    throw new DropsimError(`${name}: material must be a node material (three/webgpu's ` +
      "MeshStandardNodeMaterial, MeshPhysicalNodeMaterial, ...)");
  }
  if (placing.has(m)) {               // (its positionNode places one mesh's instances)
    throw new DropsimError(`${name}: this material already places the instances of ` +
      `${placing.get(m)}; give each mesh a material of its own (material.clone())`);
  }
  placing.set(m, name);
  const geo = new InstancedBufferGeometry().copy(geometry);
  geo.instanceCount = 1;
  const mesh = new Mesh(geo, m);
  mesh.frustumCulled = false;         // (the vertex stage places them: no bounds to test)
  // one instance a slot in use (up to the pool's high-water mark), not one a slot of it
  mesh.onBeforeRender = () => { geo.instanceCount = Math.max(1, sim.drawnSlots); };
  mesh.name = `dropsim ${name === "airDrops" ? "air" : "surface"} droplets`;
  return mesh;
}

function detailOf(name, opts) {
  const detail = opts.detail ?? 1;
  if (!Number.isInteger(detail) || detail < 0 || detail > 4) {
    throw new DropsimError(`${name}: detail=${detail} must be a whole number in [0, 4]`);
  }
  return detail;
}

/** The droplets on the surface as one instanced mesh: each a dome of its cap's contact
 * radius, ``flatten`` (default 0.6; tan(theta / 2) is a cap's at the contact angle theta)
 * times as tall along its face's normal, at its place on the body (moved with it): a marker
 * of each drop where the maps' texels are coarser than the drops, or a lens. Options as
 * :func:`airDrops`'s (the default material a paler, translucent blue), and ``geometry``: the
 * unit shape to draw (default an icosphere; a hemisphere for a cap), its y along the normal.
 * ``mesh.userData.dropsim.flatten`` is a uniform: set its value to change it live. */
export function surfaceDrops(sim, opts = {}) {
  check("surfaceDrops", opts, ["material", "detail", "flatten", "geometry"]);
  const detail = detailOf("surfaceDrops", opts), flat = opts.flatten ?? 0.6;
  if (typeof flat !== "number" || !Number.isFinite(flat) || flat <= 0 || flat > 10) {
    throw new DropsimError(`surfaceDrops: flatten=${flat} must be a number in (0, 10]`);
  }
  if (opts.geometry !== undefined && !(opts.geometry && opts.geometry.isBufferGeometry)) {
    throw new DropsimError("surfaceDrops: geometry must be a three.js BufferGeometry (a unit " +
      "shape about the origin, its y along the surface's normal)");
  }
  const t = dropletTextures(sim);
  const m = opts.material ?? new MeshStandardNodeMaterial({ color: 0x9fc6ff, roughness: 0.05,
    transparent: true, opacity: 0.85 });
  const mesh = instanced(sim, t, opts.geometry ?? new IcosahedronGeometry(1, detail), m,
    "surfaceDrops");
  const flatten = uniform(flat);
  mesh.userData.dropsim = { flatten };
  const d = dropAt(t), a = max(d.w.negate(), 0), n = dropAt(t, t.normals).xyz;
  // (a right-handed frame about the normal: the sphere's y along it, its x and z across; a
  // left-handed one would turn its triangles' winding and the dome would be culled)
  const side = abs(n.y).greaterThan(0.9).select(vec3(1, 0, 0), vec3(0, 1, 0));
  const e1 = normalize(cross(side, n)), e2 = cross(e1, n);
  const p = positionLocal;
  m.positionNode = d.xyz.add(e1.mul(p.x.mul(a))).add(n.mul(p.y.mul(a).mul(flatten)))
    .add(e2.mul(p.z.mul(a)));
  // (the ellipsoid's normal: the sphere's scaled by the inverse stretch, in that frame)
  const q = normalLocal;
  m.normalNode = transformNormalToView(normalize(e1.mul(q.x).add(n.mul(q.y.div(flatten)))
    .add(e2.mul(q.z))));
  return mesh;
}

/** The droplets in the air as one instanced mesh (an icosphere of ``detail``, default 1, a
 * slot of the pool up to its high-water mark, sim.drawnSlots), their positions and radii read in the vertex stage from the drops texture; slots
 * not in the air draw nothing. ``material``: a node material to use (default: a glossy pale
 * blue MeshStandardNodeMaterial); its positionNode is set here. Add it to the scene's root
 * (the positions are the world's). */
export function airDrops(sim, opts = {}) {
  check("airDrops", opts, ["material", "detail"]);
  const detail = detailOf("airDrops", opts);
  const t = dropletTextures(sim);
  const m = opts.material ?? new MeshStandardNodeMaterial({ color: 0x99ccff, roughness: 0.05 });
  const mesh = instanced(sim, t, new IcosahedronGeometry(1, detail), m, "airDrops");
  const d = dropAt(t);
  m.positionNode = positionLocal.mul(max(d.w, 0)).add(d.xyz);
  return mesh;
}
