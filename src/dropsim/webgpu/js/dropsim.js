// dropsim in the page: droplets on a body baked by dropsim (`dropsim export-web`), stepped on
// WebGPU by the same WGSL programs as the Python engine (`--device wgpu`), with the scene
// file's parameters (same names, defaults, ranges and messages).
//
// What runs here today, all on the GPU with the pool kept there between steps (read back only
// when asked: readDroplets, massBudget): new droplets and rain into the pool's free slots
// (emit.wgsl, emit_commit.wgsl), the air step with the raindrop drag law and the landing ray
// cast against the body's BVH (air_gather.wgsl, air.wgsl, air_events.wgsl), the surface step
// (forces, pinning, friction, adaptive substeps, the walk across edges and seams, detachment,
// evaporation, the film, sleeping: surface.wgsl) and its events (surface_events.wgsl), with
// a mass budget kept per slot. The rain's drop sizes, times and places are drawn here on the
// host (the Marshall-Palmer spectrum of the Python engine's Rain, with a seeded generator of
// this file's own); the maps of height, coverage and normals (pack_drops.wgsl, splat.wgsl,
// the liquid bridges' blur.wgsl, morph_widen.wgsl, morph_rows.wgsl and bridge_mix.wgsl,
// gutter_fill.wgsl, normals.wgsl); coalescence (attraction and merging, with the swept merge:
// coalesce_*.wgsl and the neighbour grid's grid_*.wgsl and scan_*.wgsl, as `--device wgpu`
// runs them, its host's part on the GPU too); trails (trails.wgsl's places, the slots taken
// and the mass moved on the GPU: trail_gather, trail_lay, emit_commit); the wetness with
// the wet strokes (wet_age, strokes, wet_over) and the wipers' blades over it (wipe_wet); the
// maps and the droplets as textures for a renderer (map_textures, drop_texture).

import PARAMS, { DISC_PLANS, ERF_TABLE, STREAK_LEVELS, STREAK_PITCH } from "./params.js";

export const FORMAT = "dropsim-web-body";
export const PHASE = Object.freeze({ FREE: 0, SURFACE: 1, AIR: 2 });
const SLOT_WORDS = 24;
const OUT_WORDS = 8;
const BODY_WORDS = 40;
const LEDGER_WORDS = 8;
const AIR_BODY_WORDS = 24;
const INCOMING = 16384;          // most new drops placed in one step (more wait for the next)
const GROUP = 64;
const COALESCE_DIM = 64;         // the neighbour grid's most cells a side (webgpu/coalesce.py's)
const SETUP_WORDS = 28;          // coalesce_setup.wgsl's four uniforms
const MAX_TRAIL_REQUESTS = 8192; // trail requests laid in one step (their places: 2 KB each)
const MAX_PASS_RADIUS = 8;       // maps/bridge.py's: the widest closing disc of one pass
const TRAIL_ID_BASE = 1 << 30;   // trail droplets' ids (trail_lay.wgsl; the host's are below)
const SCAN_BLOCK = 512;          // elements a workgroup of scan_block.wgsl scans
const MAX_GROUPS = 65535;
// StepParams in the order of surface.wgsl's uniform; the ints are i32
const STEP = ["dt", "rho", "gamma", "eta", "rho_air", "cd", "radius_law", "paper_k", "seam_mode",
  "rest_speed", "trail_speed", "trail_count", "trail_min_mass", "trail_spacing", "evaporation",
  "min_mass", "max_walk", "film_mass", "film_age", "sleep", "substep_length", "substep_floor",
  "substep_curvature", "max_substeps"];
const INTS = new Set(["radius_law", "seam_mode", "trail_count", "max_walk", "sleep",
  "max_substeps"]);

/** A bad value, a bad file or a missing feature: the message says which and how to fix it. */
export class DropsimError extends Error {
  constructor(message) {
    super(message);
    this.name = "DropsimError";
  }
}

// ------------------------------------------------------------------ parameters (as Python's)

function floatRepr(x) {
  if (Number.isNaN(x)) return "nan";
  if (x === Infinity) return "inf";
  if (x === -Infinity) return "-inf";
  if (Number.isInteger(x) && Math.abs(x) < 1e16) return String(x);
  const [m, e] = x.toExponential().split("e");
  const exp = parseInt(e, 10);
  if (exp >= -5 && exp < 16) {
    const digits = m.replace("-", "").replace(".", "");
    const sign = x < 0 ? "-" : "";
    if (exp < 0) return `${sign}0.${"0".repeat(-exp - 1)}${digits}`;
    const whole = digits.slice(0, exp + 1).padEnd(exp + 1, "0");
    const frac = digits.slice(exp + 1);
    return `${sign}${whole}${frac ? "." + frac : ".0"}`;
  }
  return `${m}e${exp < 0 ? "-" : "+"}${String(Math.abs(exp)).padStart(2, "0")}`;
}

/** Python's repr of a value (the messages quote values as the Python engine does). */
export function repr(v) {
  if (typeof v === "string") return `'${v.replace(/\\/g, "\\\\").replace(/'/g, "\\'")}'`;
  if (typeof v === "boolean") return v ? "True" : "False";
  if (v === null || v === undefined) return "None";
  if (typeof v === "number") return floatRepr(v);
  if (Array.isArray(v)) return `[${v.map(repr).join(", ")}]`;
  try {
    return JSON.stringify(v);
  } catch {
    return String(v);
  }
}

function short(v, n = 60) {
  const r = repr(v);
  return r.length <= n ? r : `${r.slice(0, n - 4)} ...`;
}

/** Python's format(x, "g"). */
function fmtG(x) {
  if (x === 0) return "0";
  if (!Number.isFinite(x)) return x > 0 ? "inf" : "-inf";
  const [m, e] = x.toExponential(5).split("e");
  const exp = parseInt(e, 10);
  if (exp < -4 || exp >= 6) {
    return `${m.replace(/\.?0+$/, "")}e${exp < 0 ? "-" : "+"}${String(Math.abs(exp)).padStart(2, "0")}`;
  }
  const f = x.toFixed(Math.max(0, 5 - exp));
  return f.includes(".") ? f.replace(/\.?0+$/, "") : f;
}

function rangeText(f) {
  if (f.choices) return "one of " + f.choices.map(repr).join(", ");
  const lo = f.lo === null || f.lo === undefined ? "-inf" : fmtG(f.lo);
  const hi = f.hi === null || f.hi === undefined ? "inf" : fmtG(f.hi);
  const lb = f.lo_open || f.lo === null || f.lo === undefined ? "(" : "[";
  const rb = f.hi_open || f.hi === null || f.hi === undefined ? ")" : "]";
  return `${lb}${lo}, ${hi}${rb}${f.unit ? " " + f.unit : ""}`;
}

const isNumber = (v) => typeof v === "number";

function checkVector(cls, f, v) {
  if (f.optional && (v === null || v === undefined)) return null;
  const where = `${cls}.${f.name}=${short(v)}`;
  if (f.many) {                   // (a list of vectors: params.py's _vector_value)
    if (!Array.isArray(v) || v.length === 0) {
      throw new DropsimError(`${where}: must be a non-empty list of ${f.n}-vectors`);
    }
    return v.map((x, k) => checkOne(where, f, x, `item ${k} `));
  }
  return checkOne(where, f, v, "");
}

function checkOne(where, f, v, label) {
  const u = f.unit ? ` ${f.unit}` : "";
  if (!Array.isArray(v) || v.length !== f.n || !v.every((c) => isNumber(c) && Number.isFinite(c))) {
    throw new DropsimError(`${where}: ${label}must be ${f.n} finite numbers${f.n === 3 ? " (x, y, z)" : ""}`);
  }
  if (f.most !== null && f.most !== undefined && v.some((c) => Math.abs(c) > f.most)) {
    throw new DropsimError(`${where}: each number must be within [-${fmtG(f.most)}, ${fmtG(f.most)}]${u}`);
  }
  if (f.positive && !v.every((c) => c > 0)) throw new DropsimError(`${where}: each number must be > 0`);
  if ((f.lo !== null && f.lo !== undefined && v.some((c) => c < f.lo)) ||
      (f.hi !== null && f.hi !== undefined && v.some((c) => c > f.hi))) {
    throw new DropsimError(`${where}: each number must be in [${fmtG(f.lo)}, ${fmtG(f.hi)}]${u}`);
  }
  if (f.length !== null && f.length !== undefined && Math.hypot(...v) > f.length) {
    throw new DropsimError(`${where}: its length must be at most ${fmtG(f.length)}${u}`);
  }
  return v.map(Number);
}

function checkField(cls, f, v) {
  if (f.kind === "vector") return checkVector(cls, f, v);
  const where = `${cls}.${f.name}=${short(v)}`;
  if (f.kind === "bool" || f.kind === "choice") {
    if (!f.choices.some((c) => c === v)) throw new DropsimError(`${where}: must be ${rangeText(f)}`);
    return v;
  }
  if (v === null && f.auto) return null;
  if (!isNumber(v)) throw new DropsimError(`${where}: must be a number in ${rangeText(f)}`);
  if (f.kind === "int" && !Number.isInteger(v)) {
    throw new DropsimError(`${where}: must be a whole number in ${rangeText(f)}`);
  }
  if (!Number.isFinite(v) && !(f.inf_ok && v === Infinity)) {
    throw new DropsimError(`${where}: must be a finite number in ${rangeText(f)}`);
  }
  const has = (x) => x !== null && x !== undefined;
  const bad = (has(f.lo) && (v < f.lo || (f.lo_open && v === f.lo))) ||
    (has(f.hi) && (v > f.hi || (f.hi_open && v === f.hi)));
  if (bad) throw new DropsimError(`${where}: must be in ${rangeText(f)}`);
  return v;
}

function similarity(a, b) {          // difflib's ratio, by the longest common subsequence
  const m = a.length, n = b.length;
  if (!m && !n) return 1;
  const d = Array.from({ length: m + 1 }, () => new Array(n + 1).fill(0));
  for (let i = 1; i <= m; i++) {
    for (let j = 1; j <= n; j++) {
      d[i][j] = a[i - 1] === b[j - 1] ? d[i - 1][j - 1] + 1 : Math.max(d[i - 1][j], d[i][j - 1]);
    }
  }
  return (2 * d[m][n]) / (m + n);
}

function unknownKey(where, key, allowed) {
  let best = null, score = 0.6;
  for (const a of allowed) {
    const s = similarity(String(key), a);
    if (s >= score) [best, score] = [a, s];
  }
  const hint = best ? `; did you mean ${repr(best)}?` : ".";
  return `${where}: unknown key ${repr(String(key))}${hint} Valid keys: ${[...allowed].sort().join(", ")}.`;
}

/** The validated table ``table`` ("water", "material", "surface", "environment") of the scene
 * file: ``given`` over the defaults; a wrong value throws the Python engine's message. */
export function makeParams(table, given = {}) {
  const spec = PARAMS[table];
  if (!spec) throw new DropsimError(`no parameter table ${repr(table)}: one of ${Object.keys(PARAMS).join(", ")}`);
  if (given === null || typeof given !== "object" || Array.isArray(given)) {
    throw new DropsimError(`${spec.class}: must be a table of values, not ${short(given)}`);
  }
  const names = spec.fields.map((f) => f.name);
  for (const k of Object.keys(given)) {
    if (!names.includes(k)) throw new DropsimError(unknownKey(spec.class, k, names));
  }
  const out = {};
  for (const f of spec.fields) out[f.name] = checkField(spec.class, f, k(given, f.name) ? given[f.name] : f.default);
  // a default of a float field is a float in Python (100.0), a value given is as given
  const quote = (name) => (!k(given, name) && Number.isInteger(out[name]) ? `${out[name]}.0` : short(out[name]));
  if (table === "material" && out.receding_angle > out.advancing_angle) {
    throw new DropsimError(`Material.receding_angle=${quote("receding_angle")}: must be <= ` +
      `advancing_angle=${quote("advancing_angle")}`);
  }
  return out;
}

function k(obj, name) {
  return Object.prototype.hasOwnProperty.call(obj, name);
}

function choiceCode(table, name, value) {
  return PARAMS[table].fields.find((f) => f.name === name).choices.indexOf(value);
}

// ------------------------------------------------------------------ the body file

/** {json, bin} of a binary glTF file. */
export function parseGLB(buffer) {
  const dv = new DataView(buffer);
  if (buffer.byteLength < 20 || dv.getUint32(0, true) !== 0x46546c67) {
    throw new DropsimError("not a binary glTF file (no 'glTF' magic): give the NAME.web.glb " +
      "that `dropsim export-web` or `dropsim bake --web` writes");
  }
  let off = 12, json = null, bin = null;
  while (off + 8 <= buffer.byteLength) {
    const len = dv.getUint32(off, true), type = dv.getUint32(off + 4, true);
    if (off + 8 + len > buffer.byteLength) throw new DropsimError("the glTF file is cut short");
    const chunk = buffer.slice(off + 8, off + 8 + len);
    if (type === 0x4e4f534a) json = JSON.parse(new TextDecoder().decode(chunk));
    else if (type === 0x004e4942) bin = chunk;
    off += 8 + len;
  }
  if (!json || !bin) throw new DropsimError("the glTF file has no JSON or no binary chunk");
  return { json, bin };
}

function view(json, bin, index, Type) {
  const v = json.bufferViews[index];
  return new Type(bin.slice(v.byteOffset || 0, (v.byteOffset || 0) + v.byteLength));
}

/** A body baked by dropsim, from the bytes of its ``NAME.web.glb``. */
export function readBody(buffer, name = "body") {
  const { json, bin } = parseGLB(buffer);
  const eng = json.extras && json.extras.dropsim && json.extras.dropsim.engine;
  if (!eng || eng.format !== FORMAT) {
    throw new DropsimError(`${name}: not a dropsim body for the page (no extras.dropsim.engine ` +
      `of format ${FORMAT}); write one with \`dropsim export-web BAKE_FOLDER\``);
  }
  if (eng.version !== 1) {
    throw new DropsimError(`${name}: body format version ${eng.version}; this package reads version 1`);
  }
  const tables = {};
  for (const [key, t] of Object.entries(eng.tables)) {
    tables[key] = view(json, bin, t.bufferView, Float32Array);
    if (tables[key].length !== t.rows * t.words) throw new DropsimError(`${name}: table ${key} has the wrong size`);
  }
  const prim = json.meshes[0].primitives[0];
  const acc = (i) => {
    const a = json.accessors[i];
    const T = a.componentType === 5126 ? Float32Array : a.componentType === 5125 ? Uint32Array : Uint16Array;
    return view(json, bin, a.bufferView, T);
  };
  // the file's TEXCOORD_0 has glTF's v (down from the top of an image); the mesh here has the
  // atlas's v (up), so that row 0 of a map (readMaps) is v = 0, as a DataTexture puts it, and
  // the normal map's green is along dP/dv (three.js: normalScale (1, 1))
  const uv = acc(prim.attributes.TEXCOORD_0).slice();
  for (let k = 1; k < uv.length; k += 2) uv[k] = 1 - uv[k];
  return {
    name: json.nodes && json.nodes[0] ? json.nodes[0].name : name,
    info: eng, tables, faces: eng.triangles,
    mesh: { position: acc(prim.attributes.POSITION), normal: acc(prim.attributes.NORMAL),
      uv, index: acc(prim.indices) },
  };
}

/** Fetch and read a ``NAME.web.glb``. */
export async function loadBody(url) {
  const r = await fetch(url);
  if (!r.ok) throw new DropsimError(`${url}: HTTP ${r.status}; is the body file there?`);
  return readBody(await r.arrayBuffer(), String(url));
}

// ------------------------------------------------------------------ WGSL

const INCLUDE = "//! include ";

/** The text of ``NAME.wgsl`` under ``base`` with its ``//! include`` lines pasted in (once a
 * program), as the Python engine reads them. */
export async function wgslSource(base, name, seen = new Set()) {
  const url = new URL(name.endsWith(".wgsl") ? name : `${name}.wgsl`, base);
  const r = await fetch(url);
  if (!r.ok) throw new DropsimError(`no WGSL program ${name} at ${url} (HTTP ${r.status})`);
  const out = [];
  for (const line of (await r.text()).split("\n")) {
    if (line.startsWith(INCLUDE)) {
      const inc = line.slice(INCLUDE.length).trim();
      if (!seen.has(inc)) {
        seen.add(inc);
        out.push(await wgslSource(base, inc, seen));
      }
      continue;
    }
    out.push(line);
  }
  return out.join("\n").replace(/\n+$/, "") + "\n";
}

function lineGroups(n) {
  const g = Math.ceil(Math.max(n, 1) / GROUP);
  return [Math.min(g, MAX_GROUPS), Math.ceil(g / MAX_GROUPS)];
}

// ------------------------------------------------------------------ frames and rows

function eulerXYZ(deg) {          // extrinsic x, then y, then z (scipy's "xyz"): Rz Ry Rx
  const [a, b, c] = deg.map((d) => (d * Math.PI) / 180);
  const [ca, sa, cb, sb, cc, sc] = [Math.cos(a), Math.sin(a), Math.cos(b), Math.sin(b), Math.cos(c), Math.sin(c)];
  const Rx = [1, 0, 0, 0, ca, -sa, 0, sa, ca];
  const Ry = [cb, 0, sb, 0, 1, 0, -sb, 0, cb];
  const Rz = [cc, -sc, 0, sc, cc, 0, 0, 0, 1];
  return mul(Rz, mul(Ry, Rx));
}

function rotvec(w, t) {          // exp of the rotation vector w t
  const th = Math.hypot(...w) * t;
  if (th === 0) return [1, 0, 0, 0, 1, 0, 0, 0, 1];
  const n = w.map((x) => (x * t) / th);
  const [x, y, z] = n, c = Math.cos(th), s = Math.sin(th), C = 1 - c;
  return [c + x * x * C, x * y * C - z * s, x * z * C + y * s,
    y * x * C + z * s, c + y * y * C, y * z * C - x * s,
    z * x * C - y * s, z * y * C + x * s, c + z * z * C];
}

function mul(A, B) {
  const o = new Array(9).fill(0);
  for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) for (let q = 0; q < 3; q++) o[3 * i + j] += A[3 * i + q] * B[3 * q + j];
  return o;
}

const mulTv = (R, v) => [0, 1, 2].map((j) => R[j] * v[0] + R[3 + j] * v[1] + R[6 + j] * v[2]);

function bodyRow(mat, R, trans, gravity, wind, omegaWorld, serial, alphaWorld = [0, 0, 0],
  linVel = [0, 0, 0]) {
  const row = new Float32Array(BODY_WORDS);
  const ints = new Int32Array(row.buffer);
  const th = (mat.contact_angle * Math.PI) / 180;
  const c = Math.cos(th);
  row.set(mulTv(R, gravity), 0);
  row.set(mulTv(R, wind), 3);
  row.set(mulTv(R, omegaWorld), 6);
  row.set(mulTv(R, alphaWorld), 9);
  ints[12] = serial;
  const rad = (d) => (d * Math.PI) / 180;
  row.set([mat.mu_kinetic, mat.mu_static, (Math.PI * (2 - 3 * c + c ** 3)) / 3, Math.sin(th), c, th,
    mat.pinning * (Math.cos(rad(mat.receding_angle)) - Math.cos(rad(mat.advancing_angle))),
    mat.beta, mat.adhesion], 13);
  row.set(R, 22);
  row.set(trans, 31);
  row.set(linVel, 34);
  return row;
}

const transpose = (A) => [A[0], A[3], A[6], A[1], A[4], A[7], A[2], A[5], A[8]];

/** geometry/transforms.py's rotation_vector: axis times angle (rad, at most pi) of a
 * rotation matrix (row-major), through its quaternion (Shepperd). */
function rotationVector(R) {
  const at = (i, j) => R[3 * i + j];
  const tr = at(0, 0) + at(1, 1) + at(2, 2);
  const d = [at(0, 0), at(1, 1), at(2, 2), tr];
  let k = 0;
  for (let i = 1; i < 4; i++) if (d[i] > d[k]) k = i;
  let w, v;
  if (k === 3) {
    w = 0.5 * Math.sqrt(Math.max(1 + tr, 0));
    v = [at(2, 1) - at(1, 2), at(0, 2) - at(2, 0), at(1, 0) - at(0, 1)].map((x) => x / (4 * w));
  } else {
    const i = k, j = (k + 1) % 3, l = (k + 2) % 3;
    v = [0, 0, 0];
    v[i] = 0.5 * Math.sqrt(Math.max(1 + at(i, i) - at(j, j) - at(l, l), 0));
    v[j] = (at(j, i) + at(i, j)) / (4 * v[i]);
    v[l] = (at(l, i) + at(i, l)) / (4 * v[i]);
    w = (at(l, j) - at(j, l)) / (4 * v[i]);
  }
  if (w < 0) {
    w = -w;
    v = v.map((x) => -x);
  }
  const s = Math.hypot(...v);
  const theta = 2 * Math.atan2(s, w);
  const f = s > 1e-9 ? theta / s : (2 / w) * (1 + (s * s) / (3 * w * w));
  return v.map((x) => x * f);
}

/** geometry/transforms.py's rotvec_matrix: the rotation of a rotation vector, through its
 * quaternion. */
function rotvecMatrix(r) {
  const th = Math.hypot(...r);
  const half = th > 1e-6 ? Math.sin(th / 2) / th : 0.5 - (th * th) / 48;
  const w = Math.cos(th / 2), [x, y, z] = r.map((c) => half * c);
  return [w * w + x * x - y * y - z * z, 2 * (x * y - z * w), 2 * (x * z + y * w),
    2 * (x * y + z * w), w * w - x * x + y * y - z * z, 2 * (y * z - x * w),
    2 * (x * z - y * w), 2 * (y * z + x * w), w * w - x * x - y * y + z * z];
}

/** The scene file's keyframes ([{time, translate, rotate}, ...]) checked as the Python
 * engine checks them (io/scenefile.py, geometry/transforms.py's check_turns), with each key's
 * rotation and the turn to the next made once. */
function checkKeyframes(keys) {
  if (!Array.isArray(keys) || keys.length === 0) {
    throw new DropsimError(`keyframes=${short(keys)}: must be a non-empty array of tables`);
  }
  const out = keys.map((key, k) => {
    const where = `keyframes[${k}]`;
    if (key === null || typeof key !== "object" || Array.isArray(key)) {
      throw new DropsimError(`${where}: must be a table of time, translate, rotate`);
    }
    for (const name of Object.keys(key)) {
      if (!["time", "translate", "rotate"].includes(name)) {
        throw new DropsimError(unknownKey(where, name, ["time", "translate", "rotate"]));
      }
    }
    const time = key.time === undefined ? 0 : key.time;
    if (!isNumber(time) || !Number.isFinite(time) || time < 0 || time > 1e9) {
      throw new DropsimError(`${where}.time=${short(time)}: must be a number in [0, 1e+09] s`);
    }
    return { time, translate: checkVec(`${where}.translate`, key.translate || [0, 0, 0], 3, 1e6),
      rotate: checkVec(`${where}.rotate`, key.rotate || [0, 0, 0], 3, 1e6) };
  });
  for (let k = 1; k < out.length; k++) {
    if (!(out[k].time > out[k - 1].time)) throw new DropsimError("keyframes: times must increase");
  }
  for (let k = 0; k + 1 < out.length; k++) {
    const d = out[k + 1].rotate.map((x, i) => x - out[k].rotate[i]);
    let i = 0;
    for (let j = 1; j < 3; j++) if (Math.abs(d[j]) > Math.abs(d[i])) i = j;
    if (Math.abs(d[i]) >= 180) {
      throw new DropsimError(`keyframes[${k}] to [${k + 1}]: rotate[${i}] turns ` +
        `${d[i] > 0 ? "+" : ""}${fmtG(d[i])} degrees; a turn between two keys must be under 180 ` +
        "degrees (keys are interpolated the short way): add keys in between (every 90 degrees, " +
        "say), or give angular_velocity for a steady spin");
    }
  }
  const rots = out.map((key) => eulerXYZ(key.rotate));
  const turns = rots.slice(1).map((b, k) => rotationVector(mul(transpose(rots[k]), b)));
  return { times: out.map((key) => key.time), origins: out.map((key) => key.translate), rots,
    turns, given: out };
}

/** [velocity, keyframes] of createSimulation's options, checked (null where not given). */
function checkMotion(opts) {
  const given = (x) => x !== null && x !== undefined;
  const velocity = given(opts.velocity) ? checkVec("velocity", opts.velocity, 3, 1e4) : null;
  const keyframes = given(opts.keyframes) ? checkKeyframes(opts.keyframes) : null;
  const spin = given(opts.angular_velocity) ? opts.angular_velocity : [0, 0, 0];
  if (keyframes && Array.isArray(spin) && spin.some((x) => x !== 0)) {
    throw new DropsimError("give keyframes or angular_velocity, not both");
  }
  if (keyframes && velocity) {
    throw new DropsimError("give keyframes or velocity, not both (keyframes move the body " +
      "themselves)");
  }
  return [velocity, keyframes];
}

/** The keyframed frame at ``t``: {R, origin} (geometry/transforms.py's Keyframes.__call__). */
function keyframeAt(kf, t) {
  const T = kf.times, n = T.length;
  const tc = Math.min(Math.max(t, T[0]), T[n - 1]);
  if (n === 1) return { R: kf.rots[0], origin: kf.origins[0].slice() };
  let k = 0;
  while (k + 1 < n && T[k + 1] <= tc) k += 1;
  k = Math.min(k, n - 2);
  const share = (tc - T[k]) / (T[k + 1] - T[k]);
  const R = mul(kf.rots[k], rotvecMatrix(kf.turns[k].map((x) => share * x)));
  const origin = [0, 1, 2].map((i) => kf.origins[k][i] + share * (kf.origins[k + 1][i] - kf.origins[k][i]));
  return { R, origin };
}

function stepParams(surface, water, env, dt, heated = false) {
  const p = surface;
  return {
    dt, rho: water.density, gamma: water.surface_tension, eta: water.viscosity,
    rho_air: water.air_density, cd: env.drag_coefficient,
    radius_law: choiceCode("surface", "radius_law", p.radius_law), paper_k: p.paper_radius_per_mass,
    seam_mode: choiceCode("surface", "seam_mode", p.seam_mode), rest_speed: p.rest_speed,
    trail_speed: p.trail_speed, trail_count: (1 << p.trail_subdivision) - 1,
    trail_min_mass: p.trail_min_mass, trail_spacing: p.trail_spacing, evaporation: p.evaporation,
    min_mass: p.min_mass, max_walk: p.max_walk, film_mass: p.film_mass, film_age: p.film_age,
    sleep: p.sleep && p.evaporation === 0 && !heated ? 1 : 0, substep_length: p.substep_length,
    substep_floor: p.substep_floor, substep_curvature: p.substep_curvature,
    max_substeps: p.max_substeps, boundary_layer: env.boundary_layer, lift_ratio: env.lift_ratio,
  };
}

const dot3 = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross3 = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0]];

/** The point of triangle (a, b, c) nearest p (Ericson, Real-Time Collision Detection 5.1.5). */
function closestOnTriangle(p, a, b, c) {
  const sub = (u, v) => [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
  const at = (u, v, t) => [u[0] + t * v[0], u[1] + t * v[1], u[2] + t * v[2]];
  const ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const d1 = dot3(ab, ap), d2 = dot3(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const bp = sub(p, b), d3 = dot3(ab, bp), d4 = dot3(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return at(a, ab, d1 / (d1 - d3));
  const cp = sub(p, c), d5 = dot3(ab, cp), d6 = dot3(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return at(a, ac, d2 / (d2 - d6));
  const va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
    return at(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
  }
  const den = 1 / (va + vb + vc), v = vb * den, w = vc * den;
  return [a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w, a[2] + ab[2] * v + ac[2] * w];
}

/** ``a`` as R rows of R entries (numbers, or arrays of ``k`` numbers where k > 1), or a
 * DropsimError in the Python engine's words (``what`` of shape ...: give a square ...). */
function squareRows(a, k, what, give) {
  const shape = (x) => (Array.isArray(x) ? [x.length, ...(x.length ? shape(x[0]) : [])] : []);
  const sh = shape(a);
  const want = k === 1 ? 2 : 3;
  const ok = Array.isArray(a) && a.length > 0 && sh.length === want && sh[0] === sh[1] &&
    (k === 1 || sh[2] === k) &&
    a.every((row) => Array.isArray(row) && row.length === a.length &&
      row.every((x) => (k === 1 ? isNumber(x) : Array.isArray(x) && x.length === k &&
        x.every(isNumber))));
  if (!ok) {
    const dims = k === 1 ? "(R, R)" : `(R, R, ${k})`;
    const ragged = Array.isArray(a) && a.some((row) => !Array.isArray(row) ||
      row.length !== a[0].length);
    const got = ragged ? "rows of different lengths" : `shape (${sh.join(", ")})`;
    throw new DropsimError(`${what} of ${got}: give a square ${dims} ${give}`);
  }
  return a;
}

function checkVec(name, v, n, most) {
  if (!Array.isArray(v) || v.length !== n || !v.every((x) => isNumber(x) && Number.isFinite(x))) {
    throw new DropsimError(`${name}=${short(v)}: must be ${n} finite numbers`);
  }
  if (most !== undefined && v.some((x) => Math.abs(x) > most)) {
    throw new DropsimError(`${name}=${short(v)}: each number must be within [-${fmtG(most)}, ${fmtG(most)}]`);
  }
  return v.map(Number);
}

/** Barycentric weights of ``uv`` in face ``f``'s atlas triangle (``c``: the corners table),
 * or null for a degenerate triangle. */
function faceBary(c, f, uv) {
  const o = 24 * f;
  const [ax, ay, bx, by, cx, cy] = [c[o + 3], c[o + 4], c[o + 11], c[o + 12], c[o + 19], c[o + 20]];
  const det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy);
  if (det === 0) return null;
  const l0 = ((by - cy) * (uv[0] - cx) + (cx - bx) * (uv[1] - cy)) / det;
  const l1 = ((cy - ay) * (uv[0] - cx) + (ax - cx) * (uv[1] - cy)) / det;
  return [l0, l1, 1 - l0 - l1];
}

function checkDt(dt) {
  if (!isNumber(dt) || !(dt > 0) || !(dt <= 1)) throw new DropsimError(`dt=${short(dt)}: must be in (0, 1] s`);
  return dt;
}

// ------------------------------------------------------------------ rain (as the Python Rain)

function mulberry32(seed) {       // a small seeded generator: uniform numbers in [0, 1)
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

function poisson(lam, rnd) {
  if (lam <= 0) return 0;
  if (lam < 30) {                 // Knuth
    const L = Math.exp(-lam);
    let k = 0, p = 1;
    do { k += 1; p *= rnd(); } while (p > L);
    return k - 1;
  }
  // a normal deviate (Box-Muller) with the continuity correction, for large rates
  const z = Math.sqrt(-2 * Math.log(1 - rnd())) * Math.cos(2 * Math.PI * rnd());
  return Math.max(0, Math.round(lam + Math.sqrt(lam) * z));
}

function dragForce(speed, D, law, rhoAir, muAir) {   // physics/air.py's drag_numpy
  if (law === "none") return 0;
  const Re = Math.max((rhoAir * speed * D) / muAir, 1e-12);
  let cd = (24 / Re) * (1 + 0.15 * Re ** 0.687) + 0.42 / (1 + 42500 * Re ** -1.16);
  let area = 0.25 * Math.PI * D * D;
  if (law === "raindrop") {
    const d = D * 100;
    const ar = Math.min(Math.max(1.0048 + 0.0057 * d - 2.628 * d ** 2 + 3.682 * d ** 3 - 1.677 * d ** 4, 0.3), 1);
    area *= ar ** (-2 / 3);
    cd *= 0.94 * (1 + 1.25 * (1 - ar));
  }
  return 0.5 * rhoAir * cd * area * speed * speed;
}

function terminalVelocity(D, law, water, g) {        // physics/air.py's bisection
  const w = (water.density * Math.PI * D ** 3) / 6 * g * (1 - water.air_density / water.density);
  let lo = 0, hi = 60;
  for (let k = 0; k < 80; k++) {
    const mid = 0.5 * (lo + hi);
    if (dragForce(mid, D, law, water.air_density, water.air_viscosity) < w) lo = mid; else hi = mid;
  }
  return 0.5 * (lo + hi);
}

function trapz(y, x) {
  let s = 0;
  for (let k = 1; k < x.length; k++) s += 0.5 * (y[k] + y[k - 1]) * (x[k] - x[k - 1]);
  return s;
}

/** Corner k's position (object space) of face f of a corners table (8 words a corner). */
const faceVertex = (c, f, k) => [c[24 * f + 8 * k], c[24 * f + 8 * k + 1], c[24 * f + 8 * k + 2]];

/** The uv of barycentric weights ``w`` in face f. */
const faceUv = (c, f, w) => [0, 1].map((j) =>
  w[0] * c[24 * f + 3 + j] + w[1] * c[24 * f + 11 + j] + w[2] * c[24 * f + 19 + j]);

/** The running sum of the areas of ``faces`` (Float64Array), for area-weighted draws. */
function areaSums(c, faces) {
  const cdf = new Float64Array(faces.length);
  let sum = 0;
  faces.forEach((f, k) => {
    const v = [0, 1, 2].map((j) => faceVertex(c, f, j));
    sum += 0.5 * Math.hypot(...cross3(v[1].map((x, i) => x - v[0][i]), v[2].map((x, i) => x - v[0][i])));
    cdf[k] = sum;
  });
  return cdf;
}

/** An area-weighted random point of the faces of ``cdf`` (areaSums): [their index, barycentric
 * weights] (scene.py's scatter_spawn's law: sqrt-uniform weights). */
function drawPoint(cdf, rnd) {
  const x = rnd() * cdf[cdf.length - 1];
  let lo = 0, hi = cdf.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (cdf[mid] > x) hi = mid; else lo = mid + 1;
  }
  const s = Math.sqrt(rnd()), r2 = rnd();
  return [lo, [1 - s, s * (1 - r2), s * r2]];
}

/** Python's float floor division (CPython's float_floor_div), so that a source's count of
 * droplets a step is the Python engine's to the bit. */
function floorDiv(a, b) {
  const mod = a % b;
  let div = (a - mod) / b;
  if (mod !== 0 && (b < 0) !== (mod < 0)) div -= 1;
  let fl = Math.floor(div);
  if (div - fl > 0.5) fl += 1;
  return fl;
}

/** A source on the body (the scene file's [[emitters]] with type = "source", the Python
 * engine's SurfaceSource): mass_rate kg/s released as droplets of droplet_mass kg at a uv
 * point, or at the surface point nearest an object-space point, between start and stop. */
class Source {
  constructor(given, sim) {
    const [table, part] = emitterTable(given, "source", "SurfaceSource", sim);
    const p = this.p = makeParams("source", table);
    this.body = part.index;
    if ((p.uv === null) === (p.point === null)) {
      throw new DropsimError("SurfaceSource: give exactly one of uv or point");
    }
    if (p.uv !== null) {
      this.face = part.locate(p.uv);
      if (this.face < 0) {
        throw new DropsimError(`SurfaceSource.uv=${short(p.uv)}: not on the surface of body ` +
          `${repr(part.name)} (uv points must fall inside the atlas's triangles)`);
      }
      this.uv = p.uv.slice();
    } else {                       // (the nearest surface point, its uv from its weights)
      const [f, w] = part.nearest(p.point);
      this.face = f;
      this.uv = faceUv(part._corners, f, w);
    }
    this.acc = 0;
    this.emitted = 0;
    this.emittedMass = 0;
  }

  /** The droplets of the step from ``t`` to ``t + dt``: [{face, uv, mass}]. */
  emit(t, dt) {
    const n = released(this, t, dt);
    return Array.from({ length: n }, () => ({ face: this.face, uv: this.uv, mass: this.p.droplet_mass,
      body: this.body }));
  }
}

/** How many droplets a source or sweat (``e``: its parameters p, float64 sum acc and counts)
 * releases in the step from ``t`` to ``t + dt``, its sum and counts moved on
 * (SurfaceSource.emit and Sweat.emit: the same float64 sum and floor division). */
function released(e, t, dt) {
  const p = e.p;
  if (!(p.start <= t && t < p.stop)) return 0;
  e.acc += p.mass_rate * dt;
  const n = floorDiv(e.acc, p.droplet_mass);
  if (!(n > 0)) return 0;
  e.acc -= n * p.droplet_mass;
  e.emitted += n;
  e.emittedMass += n * p.droplet_mass;
  return n;
}

/** [an emitter's table without its type and body, the part of its body (its index or name;
 * default the first)]. */
function emitterTable(given, type, cls, sim) {
  if (given === null || typeof given !== "object" || Array.isArray(given)) {
    throw new DropsimError(`${cls}: must be a table of values, not ${short(given)}`);
  }
  const g = { ...given };
  if ("type" in g) {
    if (g.type !== type) throw new DropsimError(`${cls}: type=${repr(g.type)}: this takes type "${type}"`);
    delete g.type;
  }
  let part = sim.parts[0];
  if ("body" in g) {
    part = sim.part(g.body, `${cls}.body`);
    delete g.body;
  }
  return [g, part];
}

/** Air droplets released once, in the step that reaches ``time`` (the scene file's type =
 * "drops", the Python engine's Drops): world positions, one velocity and one mass for all. */
class DropsEmitter {
  constructor(given, sim) {
    this.p = makeParams("drops", emitterTable(given, "drops", "Drops", sim)[0]);
    this.air = true;                 // (its drops go to the air, the others' to the surface)
    this.done = false;
    this.emitted = 0;
    this.emittedMass = 0;
  }

  /** The drops of the step from ``t`` to ``t + dt``: [{x, v, m}]. */
  emit(t, dt) {
    const p = this.p;
    if (this.done || t + dt <= p.time) return [];
    this.done = true;
    this.emitted = p.positions.length;
    this.emittedMass = p.mass * p.positions.length;
    return p.positions.map((x) => ({ x, v: p.velocity, m: p.mass }));
  }
}

/** An initial scatter of ``count`` droplets over the body, area-weighted, at the first step
 * (the scene file's type = "condensation", the Python engine's Condensation): the diameters of
 * their equivalent spheres log-normal with median ``median_diameter`` (m) and geometric
 * standard deviation ``sigma``. The places and sizes are drawn with the page's own seeded
 * generator (the same law as Python's, not the same numbers). */
class CondensationEmitter {
  constructor(given, sim, index) {
    const [table, part] = emitterTable(given, "condensation", "Condensation", sim);
    this.p = makeParams("condensation", table);
    this.sim = sim;
    this.part = part;
    this.rnd = mulberry32(sim.seed * 104729 + index + 17);
    this.done = false;
    this.emitted = 0;
    this.emittedMass = 0;
  }

  /** The droplets of the first step: [{face, uv, mass}] (none after it). */
  emit() {
    if (this.done) return [];
    this.done = true;
    const sim = this.sim, part = this.part, p = this.p, c = part._corners, rnd = this.rnd;
    if (!part._areaCdf) part._areaCdf = areaSums(c, Array.from({ length: part.faces }, (_, f) => f));
    const cdf = part._areaCdf;
    const normal = () => {                // (Box-Muller)
      const u = 1 - rnd(), v = rnd();
      return Math.sqrt(-2 * Math.log(u)) * Math.cos(2 * Math.PI * v);
    };
    const out = [];
    for (let k = 0; k < p.count; k++) {
      const [f, w] = drawPoint(cdf, rnd);
      const uv = faceUv(c, f, w);
      const D = p.median_diameter * Math.exp(Math.log(p.sigma) * normal());
      const mass = (sim.water.density * Math.PI * D ** 3) / 6;
      out.push({ face: f, uv, mass, body: part.index });
      this.emittedMass += mass;
    }
    this.emitted = out.length;
    return out;
  }
}

/** Sweat (the scene file's type = "sweat", the Python engine's Sweat): ``pores`` sources
 * scattered area-weighted over the surface within ``radius`` m of an object-space ``point``,
 * releasing ``mass_rate`` kg/s between them as droplets of ``droplet_mass`` kg, the pores in
 * turn. The pores are placed by the page's own seeded generator (the same law as Python's,
 * not the same places); the count a step is Python's to the bit (as a Source's). */
class SweatEmitter {
  constructor(given, sim, index) {
    const [table, part] = emitterTable(given, "sweat", "Sweat", sim);
    const p = this.p = makeParams("sweat", table);
    const c = part._corners, F = part.faces;
    this.body = part.index;
    const vtx = (f, k) => faceVertex(c, f, k);
    const dist = (x) => Math.hypot(x[0] - p.point[0], x[1] - p.point[1], x[2] - p.point[2]);
    const near = [];
    let nearest = Infinity;
    for (let f = 0; f < F; f++) {
      const d = Math.min(dist(vtx(f, 0)), dist(vtx(f, 1)), dist(vtx(f, 2)));
      nearest = Math.min(nearest, d);
      if (d <= p.radius) near.push(f);
    }
    if (!near.length) {
      throw new DropsimError(`Sweat: no surface of body ${repr(part.name)} within radius=` +
        `${fmtG(p.radius)} m of point=${short(p.point)} (the nearest is ${fmtG(nearest)} m away); ` +
        "move the point onto the body (object space, m) or widen the radius");
    }
    const cdf = areaSums(c, near);
    const rnd = mulberry32(sim.seed * 15485863 + 0x5ea7 + index);
    this.face = [];
    this.uv = [];
    for (let tries = 0; tries < 64 * 4 * p.pores && this.face.length < p.pores; tries++) {
      const [k, w] = drawPoint(cdf, rnd), f = near[k];
      const v = [0, 1, 2].map((j) => vtx(f, j));
      const q = [0, 1, 2].map((i) => w[0] * v[0][i] + w[1] * v[1][i] + w[2] * v[2][i]);
      if (dist(q) > p.radius) continue;
      this.face.push(f);
      this.uv.push(faceUv(c, f, w));
    }
    if (this.face.length < p.pores) {
      throw new DropsimError(`Sweat: could not place ${p.pores} pores within radius=` +
        `${fmtG(p.radius)} m of point=${short(p.point)} on body ${repr(part.name)}; widen the radius`);
    }
    this.acc = 0;
    this.next = 0;
    this.emitted = 0;
    this.emittedMass = 0;
  }

  /** The droplets of the step from ``t`` to ``t + dt``: [{face, uv, mass}]. */
  emit(t, dt) {
    const p = this.p, n = released(this, t, dt);
    const out = Array.from({ length: n }, (_, i) => {
      const k = (this.next + i) % p.pores;
      return { face: this.face[k], uv: this.uv[k], mass: p.droplet_mass, body: this.body };
    });
    this.next = (this.next + n) % p.pores;
    return out;
  }
}

/** Rain with the scene file's [[rain]] keys (intensity mm/h, height, center, shape, size,
 * radius, d_min, d_max, normalise, start, stop, aim): the Marshall-Palmer spectrum of drop
 * sizes at their terminal speeds, normalised to the intensity, as the Python engine's Rain. */
class Rain {
  constructor(given, sim) {
    this.p = makeParams("rain", given);
    if (!(this.p.d_max > this.p.d_min)) {
      throw new DropsimError(`Rain.d_max=${short(this.p.d_max)}: must be larger than d_min`);
    }
    if (sim.environment.drag_law === "none") {
      throw new DropsimError("rain needs a drag law for its terminal speeds: set " +
        "environment.drag_law to 'raindrop' or 'sphere'");
    }
    const p = this.p;
    const g = Math.hypot(...sim.environment.gravity) || 9.81;
    const N = 4001;
    this.D = Float64Array.from({ length: N }, (_, k) => p.d_min + ((p.d_max - p.d_min) * k) / (N - 1));
    this.vt = this.D.map((D) => terminalVelocity(D, sim.environment.drag_law, sim.water, g));
    const lam = 4.1 * p.intensity ** -0.21 * 1e3;
    let flux = this.D.map((D, k) => 8000e3 * Math.exp(-lam * D) * this.vt[k]);
    const vol = trapz(flux.map((f, k) => (f * Math.PI * this.D[k] ** 3) / 6), this.D);
    if (p.normalise) flux = flux.map((f) => (f * (p.intensity / 1000 / 3600)) / vol);
    this.numberFlux = trapz(flux, this.D);
    this.waterFlux = trapz(flux.map((f, k) => (f * Math.PI * this.D[k] ** 3) / 6), this.D);
    const cdf = new Float64Array(N);
    for (let k = 1; k < N; k++) cdf[k] = cdf[k - 1] + 0.5 * (flux[k] + flux[k - 1]) * (this.D[k] - this.D[k - 1]);
    this.cdf = cdf.map((c) => c / cdf[N - 1]);
    this.area = p.shape === "rect" ? p.size[0] * p.size[1] : Math.PI * p.radius ** 2;
    this.rnd = mulberry32(sim.seed * 7919 + sim.rains.length + 1);
    this.emitted = 0;
    this.emittedMass = 0;
    const [lo, hi] = sim.heightRange();
    this.fall = Math.max(p.height - 0.5 * (lo + hi), 0);
  }

  _interp(x, xs, ys) {            // numpy's interp on a rising table
    if (x <= xs[0]) return ys[0];
    const n = xs.length;
    if (x >= xs[n - 1]) return ys[n - 1];
    let a = 0, b = n - 1;
    while (b - a > 1) {
      const m = (a + b) >> 1;
      if (xs[m] <= x) a = m; else b = m;
    }
    const t = (x - xs[a]) / (xs[b] - xs[a] || 1);
    return ys[a] + t * (ys[b] - ys[a]);
  }

  /** The step's new drops: {x, v, m} lists. */
  emit(t, dt, env, rho) {
    const p = this.p;
    if (!(p.start <= t && t < p.stop)) return [];
    const n = poisson(this.numberFlux * this.area * dt, this.rnd);
    const out = [];
    const gust = Math.sin((2 * Math.PI * t) / env.gust_period);
    const wind = env.wind.map((w, k) => w + env.gust[k] * gust);
    for (let k = 0; k < n; k++) {
      const D = this._interp(this.rnd(), this.cdf, this.D);
      const vt = this._interp(D, this.D, this.vt);
      let x, z;
      if (p.shape === "rect") {
        x = (this.rnd() - 0.5) * p.size[0];
        z = (this.rnd() - 0.5) * p.size[1];
      } else {
        const r = p.radius * Math.sqrt(this.rnd()), a = this.rnd() * 2 * Math.PI;
        x = r * Math.cos(a);
        z = r * Math.sin(a);
      }
      x += p.center[0];
      z += p.center[1];
      if (p.aim === "upwind") {
        x -= (env.wind[0] * this.fall) / vt;
        z -= (env.wind[2] * this.fall) / vt;
      }
      const y = p.height - this.rnd() * vt * dt;
      const m = (rho * Math.PI * D ** 3) / 6;
      out.push({ x: [x, y, z], v: [wind[0], wind[1] - vt, wind[2]], m });
      this.emitted += 1;
      this.emittedMass += m;
    }
    return out;
  }
}

// ------------------------------------------------------------------ the simulation

/** The placement, motion and material keys of a body (createSimulation's, or an entry of its
 * ``bodies``). */
const BODY_KEYS = ["rotate", "translate", "angular_velocity", "tilt", "velocity", "keyframes",
  "material"];

/** One body of a simulation: its file, where its rows start in the simulation's tables, its
 * placement, motion and material, and its heat, flow and maps. */
class Part {
  constructor(body, index, o, offsets) {
    this.body = body;
    this.index = index;
    this.name = body.name;
    this.faces = body.faces;
    Object.assign(this, offsets);   // faceOffset, heOffset, nodeOffset, triOffset
    this._corners = body.tables.corners;
    this._faces = body.tables.faces;
    this._givenMaterial = { ...o.material };
    this.material = makeParams("material", o.material);
    this.rotate = checkVec("rotate", o.rotate, 3, 1e6);
    this.tilt = checkVec("tilt", o.tilt, 2, 90);
    this.translate = checkVec("translate", o.translate, 3, 1e6);
    this.spin = checkVec("angular_velocity", o.angular_velocity, 3, 1e4);
    [this.velocity, this.keyframes] = checkMotion(o);
    this.serial = 1;
    this._frameKey = null;
    this._heat = null;
    this._flow = null;
  }

  /** The frame at ``t`` (Simulation.frame). */
  frame(t) {
    const tilt = mul(eulerXYZ([0, 0, this.tilt[1]]), eulerXYZ([this.tilt[0], 0, 0]));
    if (this.keyframes) {
      const k = keyframeAt(this.keyframes, t);
      return { R: mul(tilt, k.R), origin: k.origin };
    }
    const v = this.velocity || [0, 0, 0];
    return { R: mul(rotvec(this.spin, t), mul(tilt, eulerXYZ(this.rotate))),
      origin: this.translate.map((x, i) => x + v[i] * t) };
  }

  get moving() {
    return Boolean(this.keyframes) || Boolean(this.velocity && this.velocity.some((x) => x !== 0))
      || this.spin.some((x) => x !== 0);
  }

  /** The motion at ``t`` over a step ``dt`` (Simulation.motion). */
  motion(t, dt) {
    const f0 = this.frame(t);
    const z = [0, 0, 0];
    if (!this.moving) return { ...f0, velocity: z, acceleration: z, omega: z, alpha: z };
    const fm = this.frame(t - dt), fp = this.frame(t + dt);
    const velocity = [0, 1, 2].map((i) => (fp.origin[i] - fm.origin[i]) / (2 * dt));
    const acceleration = [0, 1, 2].map((i) =>
      (fp.origin[i] - 2 * f0.origin[i] + fm.origin[i]) / (dt * dt));
    let omega = this.spin.slice(), alpha = z;
    if (this.keyframes) {
      const wm = rotationVector(mul(f0.R, transpose(fm.R))).map((x) => x / dt);
      const wp = rotationVector(mul(fp.R, transpose(f0.R))).map((x) => x / dt);
      omega = [0, 1, 2].map((i) => 0.5 * (wm[i] + wp[i]));
      alpha = [0, 1, 2].map((i) => (wp[i] - wm[i]) / dt);
    }
    return { ...f0, velocity, acceleration, omega, alpha };
  }

  /** Lowest and highest world y now (a moving body: its place at t = 0 and the sphere about
   * it, as the Python engine takes its bodies' reach; a spinning one's sphere). */
  heightRange(time) {
    const f = this.frame(this.moving && (this.keyframes || this.velocity) ? 0 : time);
    const R = f.R, P = this.body.mesh.position, tr = f.origin;
    let lo = Infinity, hi = -Infinity;
    const n = P.length / 3;
    const w = [];
    for (let k = 0; k < n; k++) {
      const p = [P[3 * k], P[3 * k + 1], P[3 * k + 2]];
      const x = [0, 1, 2].map((i) => R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2] + tr[i]);
      w.push(x);
      lo = Math.min(lo, x[1]);
      hi = Math.max(hi, x[1]);
    }
    if (this._reach) {          // (a deforming body: its reach over its motion, sampled)
      lo = Math.min(lo, this._reach[0]);
      hi = Math.max(hi, this._reach[1]);
    }
    if (this.moving) {
      const c = [0, 1, 2].map((i) => w.reduce((s, x) => s + x[i], 0) / n);
      const r = Math.max(...w.map((x) => Math.hypot(x[0] - c[0], x[1] - c[1], x[2] - c[2])));
      lo = Math.min(lo, c[1] - r);
      hi = Math.max(hi, c[1] + r);
    }
    return [lo, hi];
  }

  /** The face (of this body, its own index) whose atlas triangle holds ``uv``, or -1. */
  locate(uv) {
    const c = this._corners;
    let best = -1, score = -Infinity;
    for (let f = 0; f < this.faces; f++) {
      const l = faceBary(c, f, uv);
      if (!l) continue;
      const m = Math.min(...l);
      if (m > score) [best, score] = [f, m];
    }
    return score >= -1e-6 ? best : -1;
  }

  /** The face (its own index) nearest a point (object space) and the point's weights in it. */
  nearest(x) {
    const P = this._corners;
    let best = Infinity, bf = 0, bq = null;
    for (let f = 0; f < this.faces; f++) {
      const v = [0, 1, 2].map((k) => faceVertex(P, f, k));
      const q = closestOnTriangle(x, v[0], v[1], v[2]);
      const d = Math.hypot(q[0] - x[0], q[1] - x[1], q[2] - x[2]);
      if (d < best) { best = d; bf = f; bq = q; }
    }
    const v = [0, 1, 2].map((k) => faceVertex(P, bf, k));
    const e1 = v[1].map((c, i) => c - v[0][i]), e2 = v[2].map((c, i) => c - v[0][i]);
    const d = bq.map((c, i) => c - v[0][i]);
    const a11 = dot3(e1, e1), a12 = dot3(e1, e2), a22 = dot3(e2, e2);
    const b1 = dot3(d, e1), b2 = dot3(d, e2), det = a11 * a22 - a12 * a12;
    const l1 = det > 0 ? (a22 * b1 - a12 * b2) / det : 0, l2 = det > 0 ? (a11 * b2 - a12 * b1) / det : 0;
    return [bf, [1 - l1 - l2, l1, l2]];
  }

  /** The normal of the face nearest a point (object space), as Wiper's default axis. */
  normalNearest(x) {
    const F = this._faces, [f] = this.nearest(x);
    return [F[36 * f], F[36 * f + 1], F[36 * f + 2]];
  }
}

/** The bodies' tables as one (surface.wgsl's and air.wgsl's): each body's rows after the
 * last's, its faces' body, neighbours and border half-edges and its half-edges' faces and
 * twins moved by where its rows start (as physics/model.py's build_model lays several
 * bodies out); returns [tables, offsets]. */
function joinTables(bodies) {
  // (a body without border half-edges has one row of zeros, which no face names: left out)
  const rows = bodies.map((b) => {
    const fi = new Int32Array(b.tables.faces.buffer, b.tables.faces.byteOffset, 36 * b.faces);
    let most = -1;
    for (let f = 0; f < b.faces; f++) for (let c = 0; c < 3; c++) most = Math.max(most, fi[36 * f + 28 + 3 * c]);
    return { corners: b.tables.corners.length, faces: b.tables.faces.length, hes: 20 * (most + 1),
      bvh_nodes: b.tables.bvh_nodes.length, bvh_tris: b.tables.bvh_tris.length };
  });
  const offsets = [];
  let F = 0, H = 0, N = 0, T = 0;
  bodies.forEach((b, k) => {
    offsets.push({ faceOffset: F, heOffset: H, nodeOffset: N, triOffset: T, heRows: rows[k].hes / 20,
      nodeRows: rows[k].bvh_nodes / 8, triRows: rows[k].bvh_tris / 12 });
    F += b.faces;
    H += rows[k].hes / 20;
    N += rows[k].bvh_nodes / 8;
    T += rows[k].bvh_tris / 12;
  });
  const cat = (key) => {
    const n = rows.reduce((s, r) => s + r[key], 0);
    const out = new Float32Array(Math.max(n, key === "hes" ? 20 : 0));
    let at = 0;
    bodies.forEach((b, k) => {
      out.set(b.tables[key].subarray(0, rows[k][key]), at);
      at += rows[k][key];
    });
    return out;
  };
  const out = { corners: cat("corners"), faces: cat("faces"), hes: cat("hes"),
    bvh_nodes: cat("bvh_nodes"), bvh_tris: cat("bvh_tris") };
  const fi = new Int32Array(out.faces.buffer), hi = new Int32Array(out.hes.buffer);
  const move = (x, by) => (x >= 0 ? x + by : x);
  bodies.forEach((b, k) => {
    const { faceOffset: fo, heOffset: ho } = offsets[k];
    for (let f = fo; f < fo + b.faces; f++) {
      fi[36 * f + 25] = k;
      for (let c = 0; c < 3; c++) {
        fi[36 * f + 26 + 3 * c] = move(fi[36 * f + 26 + 3 * c], fo);
        fi[36 * f + 28 + 3 * c] = move(fi[36 * f + 28 + 3 * c], ho);
      }
    }
    for (let h = ho; h < ho + rows[k].hes / 20; h++) {
      hi[20 * h] += fo;
      hi[20 * h + 2] = move(hi[20 * h + 2], ho);
    }
  });
  return [out, offsets];
}

/** Droplets on one body or more, stepped on a WebGPU device. Make one with
 * :func:`createSimulation`. */
export class Simulation {
  constructor(device, bodies, programs, opts) {
    this.device = device;
    this.programs = programs;
    this.capacity = opts.capacity;
    this.dt = opts.dt;
    this.maxSteps = opts.maxStepsPerFrame;
    this.seed = opts.seed;
    this.bound = 0;              // no slot at or above this has ever been used
    this.nextId = 0;
    this.time = 0;
    this.steps = 0;
    this.added = 0;              // kg put in, float64 here
    this.accumulator = 0;
    this.pending = [];           // new drops (24-word slots) not yet in the pool
    this._given = { water: { ...opts.water }, surface: { ...opts.surface },
      environment: { ...opts.environment } };
    this.water = makeParams("water", opts.water);
    this.surface = makeParams("surface", opts.surface);
    this.environment = makeParams("environment", opts.environment);
    this.maps = makeParams("maps", opts.maps);
    const [t, offsets] = joinTables(bodies);
    /** The bodies, in the order given: each one's file (loadBody's), index and name, and
     * where its faces start in the pool's face numbers (faceOffset). */
    this.parts = bodies.map((b, k) => {
      try {
        return new Part(b, k, opts.bodies[k], offsets[k]);
      } catch (e) {      // (with several bodies, which one's value it was)
        if (bodies.length > 1 && e instanceof DropsimError) {
          throw new DropsimError(`bodies[${k}] (${repr(b.name)}): ${e.message}`);
        }
        throw e;
      }
    });
    const names = this.parts.map((q) => q.name);
    const twice = names.find((x, k) => names.indexOf(x) !== k);
    if (twice !== undefined) {
      throw new DropsimError(`two bodies are named ${repr(twice)}: give each body file its own ` +
        "name (dropsim export-web NAME), so that emitters and wipers can name their body");
    }
    this._killKey = null;
    this.rains = [];
    this.sources = [];
    this.emitters = [];             // (drops, condensation)
    this._texturesDirty = false;
    const U = GPUBufferUsage;
    const buf = (data, usage) => {
      const b = device.createBuffer({ size: Math.max(16, data.byteLength), usage: usage | U.COPY_DST });
      device.queue.writeBuffer(b, 0, data);
      return b;
    };
    const storage = (bytes, extra = 0) => device.createBuffer({ size: Math.max(16, bytes),
      usage: U.STORAGE | U.COPY_DST | U.COPY_SRC | extra });
    const C = this.capacity, NB = this.parts.length;
    this._tables = t;
    this.buffers = {
      corners: buf(t.corners, U.STORAGE), faces: buf(t.faces, U.STORAGE), hes: buf(t.hes, U.STORAGE),
      nodes: buf(t.bvh_nodes, U.STORAGE), tris: buf(t.bvh_tris, U.STORAGE),
      bodies: storage(NB * BODY_WORDS * 4), airBodies: storage(NB * AIR_BODY_WORDS * 4),
      slots: storage(C * SLOT_WORDS * 4), outs: storage(C * OUT_WORDS * 4),
      ledger: storage(C * LEDGER_WORDS * 4), free: storage(C * 4), counters: storage(32),
      drops: storage(C * 12 * 4), hits: storage(C * 8 * 4),
      motion: storage(32),           // (surface.wgsl's deforming-body motion: none here)
      heat: storage(NB * 5 * 4),     // (surface.wgsl's heated zones: none yet)
      wipeOuts: storage(C * 16),     // (wipe.wgsl's events)
      wipers: storage(16),           // (wipe.wgsl's blades: addWiper)
      uWipe: device.createBuffer({ size: 32, usage: U.UNIFORM | U.COPY_DST }),
      incoming: storage(INCOMING * SLOT_WORDS * 4),
      step: device.createBuffer({ size: 112, usage: U.UNIFORM | U.COPY_DST }),
      air: device.createBuffer({ size: 80, usage: U.UNIFORM | U.COPY_DST }),
      n: device.createBuffer({ size: 16, usage: U.UNIFORM | U.COPY_DST }),
      emit: device.createBuffer({ size: 16, usage: U.UNIFORM | U.COPY_DST }),
    };
    this.wipers = [];
    for (const r of opts.rain) this.addRain(r);
  }

  /** The first body's file (loadBody's): the body of a simulation of one. */
  get body() {
    return this.parts[0].body;
  }

  /** The bodies' files, in the order given. */
  get bodies() {
    return this.parts.map((q) => q.body);
  }

  /** The body ``which`` (its index or its file's name) as a part; ``what`` names the asker in
   * the message of a wrong one. */
  part(which = 0, what = "body") {
    if (Number.isInteger(which) && which >= 0 && which < this.parts.length) return this.parts[which];
    if (typeof which === "string") {
      const q = this.parts.find((x) => x.name === which);
      if (q) return q;
    }
    const n = this.parts.length;
    throw new DropsimError(`${what}=${short(which)}: the simulation's bod${n > 1 ? "ies are" : "y is"} ` +
      `${n > 1 ? `0 to ${n - 1}` : "0"} or by name ${this.parts.map((q) => repr(q.name)).join(", ")}`);
  }

  /** The material of body ``which`` (default the first). */
  materialOf(which = 0) {
    return this.part(which).material;
  }

  /** The first body's material (the material of a simulation of one). */
  get material() {
    return this.parts[0].material;
  }

  /** Whether any body moves. */
  get moving() {
    return this.parts.some((q) => q.moving);
  }

  /** A wiper (the scene file's [[wipers]] keys, Scene.add_wiper; ``body``: its index or
   * name, default the first): a blade on an arm turning about ``pivot`` (object space) that pushes the drops it meets
   * ahead of it, leaves a film and sheds drops pushed over an edge (wipe.wgsl, as the Python
   * engines do). A wrong value throws with the Python engine's words. Returns its index. */
  addWiper(given = {}) {
    if (given === null || typeof given !== "object" || Array.isArray(given)) {
      throw new DropsimError(`Wiper: must be a table of values, not ${short(given)}`);
    }
    const { body, ...rest } = given;
    const part = body === undefined ? this.parts[0] : this.part(body, "Wiper.body");
    const w = makeParams("wiper", rest);
    if (w.sweep === 0) throw new DropsimError("Wiper.sweep=0: must not be 0 (a blade that never moves)");
    if (w.blade > 2 * w.arm) {
      throw new DropsimError(`Wiper.blade=${short(w.blade)}: must be at most 2 arm ` +
        `(${short(2 * w.arm)}: the blade would cross the pivot)`);
    }
    if (Math.ceil(w.blade / STREAK_PITCH) + 1 > STREAK_LEVELS.length) {
      throw new DropsimError(`Wiper.blade=${short(w.blade)}: at most ` +
        `${fmtG((STREAK_LEVELS.length - 1) * STREAK_PITCH)} m in the page (its streaks' table)`);
    }
    const len = (v) => Math.hypot(v[0], v[1], v[2]);
    if (!(len(w.rest) > 0)) throw new DropsimError("Wiper.rest=(0, 0, 0): must be a direction");
    if (w.axis !== null && !(len(w.axis) > 0)) throw new DropsimError("Wiper.axis=(0, 0, 0): must be a direction");
    let a = w.axis !== null ? w.axis : part.normalNearest(w.pivot);
    a = a.map((x) => x / len(a));
    const ra = dot3(w.rest, a);
    let e1 = w.rest.map((x, k) => x - ra * a[k]);
    if (!(len(e1) > 1e-9 * len(w.rest))) {
      throw new DropsimError(`Wiper.rest=${short(w.rest)}: lies along the axis ${short(a)}; ` +
        "give a direction across it");
    }
    e1 = e1.map((x) => x / len(e1));
    const e2 = cross3(a, e1);
    const lo = w.arm - 0.5 * w.blade, hi = w.arm + 0.5 * w.blade;
    const P = part._corners;
    let near = Infinity, meets = false;
    for (let c = 0; c < P.length / 8; c++) {
      const r = [0, 1, 2].map((k) => P[8 * c + k] - w.pivot[k]);
      const along = dot3(r, a), rho = len(r.map((x, k) => x - along * a[k]));
      near = Math.min(near, len(r));
      if (rho >= lo && rho <= hi && Math.abs(along) <= w.arm) meets = true;
    }
    if (!meets) {
      throw new DropsimError(`Wiper: its blade (radii ${fmtG(lo)} to ${fmtG(hi)} m from the ` +
        `pivot ${short(w.pivot)}) never meets the body ${repr(part.name)} (its surface is ` +
        `${fmtG(near)} m from the pivot at the nearest); pivot, arm and blade are in the body's ` +
        "object space, in metres");
    }
    this.wipers.push({ w, axis: a, e1, e2, part });
    if (this.buffers.wipers) this.buffers.wipers.destroy();
    this.buffers.wipers = this.device.createBuffer({ size: this.wipers.length * 128,
      usage: GPUBufferUsage.STORAGE | GPUBufferUsage.COPY_DST });
    return this.wipers.length - 1;
  }

  /** A source of droplets on the body (the scene file's [[emitters]] with type = "source":
   * uv or point, mass_rate, droplet_mass, start, stop); a wrong value throws with the Python
   * engine's words. Returns it (its emitted, emittedMass). */
  addSource(given = {}) {
    const src = new Source(given, this);
    this.sources.push(src);
    return src;
  }

  /** Air droplets released once (the scene file's type = "drops" keys: positions, velocity,
   * mass, time); returns the emitter (its emitted, emittedMass). */
  addDrops(given = {}) {
    const e = new DropsEmitter(given, this);
    this.emitters.push(e);
    return e;
  }

  /** Condensation on the body (the scene file's type = "condensation" keys: count,
   * median_diameter, sigma), at the next step; returns the emitter. */
  addCondensation(given = {}) {
    const e = new CondensationEmitter(given, this, this.emitters.length);
    this.emitters.push(e);
    return e;
  }

  /** Sweat on the body (the scene file's type = "sweat" keys: point, radius, pores,
   * mass_rate, droplet_mass, start, stop); returns the emitter. */
  addSweat(given = {}) {
    const e = new SweatEmitter(given, this, this.emitters.length);
    this.emitters.push(e);
    return e;
  }

  /** An emitter by the scene file's [[emitters]] table: its ``type`` is "rain", "source",
   * "drops", "condensation" or "sweat". */
  addEmitter(given = {}) {
    const type = given && given.type;
    if (type === "rain") {
      const { type: _, ...rain } = given;
      return this.addRain(rain);
    }
    if (type === "source") return this.addSource(given);
    if (type === "drops") return this.addDrops(given);
    if (type === "condensation") return this.addCondensation(given);
    if (type === "sweat") return this.addSweat(given);
    throw new DropsimError(`emitter type=${repr(type)}: one of "rain", "source", "drops", ` +
      '"condensation", "sweat"');
  }

  /** wipe.wgsl's table for the step from the time now (wipers.py's WipeStage.motion);
   * false when no blade moves. */
  _wipeTable(dt) {
    const T = new Float32Array(32 * this.wipers.length), Ti = new Int32Array(T.buffer);
    let moving = false;
    this.wipers.forEach(({ w, axis, e1, e2, part }, k) => {
      const o = 32 * k, p0 = wiperAngle(w, this.time), p1 = wiperAngle(w, this.time + dt);
      Ti[o] = part.index;
      T.set(w.pivot, o + 1); T.set(axis, o + 4); T.set(e1, o + 7); T.set(e2, o + 10);
      T[o + 13] = w.arm - 0.5 * w.blade; T[o + 14] = w.arm + 0.5 * w.blade; T[o + 15] = w.film;
      T[o + 16] = p0; T[o + 17] = p1; T[o + 27] = dt;
      if (p0 === p1) return;
      moving = true;
      const s = p1 > p0 ? 1 : -1, c0 = Math.cos(p0), s0 = Math.sin(p0), c1 = Math.cos(p1), s1 = Math.sin(p1);
      T.set(e2.map((x, j) => s * (c0 * x - s0 * e1[j])), o + 18);
      T.set(e2.map((x, j) => s * (c1 * x - s1 * e1[j])), o + 21);
      T.set(e1.map((x, j) => c0 * x + s0 * e2[j]), o + 24);
    });
    return moving ? T : false;
  }

  /** The wipers' blades at time ``t`` (default now), each in its body's frame (m): for each
   * wiper {inner, outer} (the blade's ends, at arm -+ blade / 2 from the pivot along the
   * arm), {axis} (the pivot's axis), {angle} (rad from rest), as the steps sweep them, and
   * {body} (its body's index). */
  wiperBlades(t = this.time) {
    return this.wipers.map(({ w, axis, e1, e2, part }) => {
      const phi = wiperAngle(w, t), c = Math.cos(phi), sn = Math.sin(phi);
      const d = e1.map((x, j) => c * x + sn * e2[j]);
      const at = (r) => w.pivot.map((x, j) => x + r * d[j]);
      return { inner: at(w.arm - 0.5 * w.blade), outer: at(w.arm + 0.5 * w.blade),
        axis: [...axis], angle: phi, body: part.index };
    });
  }

  /** A heated zone (Scene.set_heat): ``image`` R rows of R numbers in [0, 1] over the
   * body's atlas, rows by v (row 0 at v = 0), adds ``rate`` x image kg/(m s) to the
   * evaporation there (dm/dt = -k a); null removes it; ``body``: its index or name (default
   * the first). While heated no droplet sleeps. A wrong image or rate throws with the reason
   * and changes nothing. */
  setHeat(image, rate, body = 0) {
    const part = this.part(body, "setHeat body");
    if (image === null || image === undefined) {
      part._heat = null;
    } else {
      const rows = squareRows(image, 1, "heat image", "image of values in [0, 1]");
      const R = rows.length, data = new Float32Array(R * R);
      rows.forEach((row, j) => row.forEach((x, i) => { data[j * R + i] = x; }));
      let lo = Infinity, hi = -Infinity;
      for (const x of data) { lo = Math.min(lo, x); hi = Math.max(hi, x); }
      if (!data.every(Number.isFinite) || lo < 0 || hi > 1) {
        throw new DropsimError("heat image: its values must be finite and in [0, 1] " +
          `(they are in [${fmtG(lo)}, ${fmtG(hi)}])`);
      }
      if (!isNumber(rate) || !Number.isFinite(rate) || rate < 0 || rate > 1) {
        throw new DropsimError(`heat rate=${short(rate)}: must be a number in [0, 1] ` +
          "kg/(m s) (the evaporation added where the image is 1)");
      }
      part._heat = { R, data, rate };
    }
    this._texturesDirty = true;
    part.serial += 1;
  }

  /** A flow texture (Scene.set_flow): ``flow`` R rows of R [x, y, z] over the body's atlas,
   * rows by v (row 0 at v = 0), the air over the surface per unit free-stream speed in the
   * body's frame, relative to its surface; the drops there meet that times the wind's speed
   * relative to the body instead of the free stream. null removes it; ``body``: its index or
   * name (default the first); a wrong one throws. */
  setFlow(flow, body = 0) {
    const part = this.part(body, "setFlow body");
    if (flow === null || flow === undefined) {
      part._flow = null;
    } else {
      const rows = squareRows(flow, 3, "flow texture", "array of the air's velocity over the " +
        "surface per unit free-stream speed (x, y, z in the body's frame)");
      const R = rows.length, data = new Float32Array(3 * R * R);
      rows.forEach((row, j) => row.forEach((v, i) => data.set(v, 3 * (j * R + i))));
      if (!data.every(Number.isFinite)) {
        throw new DropsimError("flow texture: its values must be finite (it has NaN or inf)");
      }
      let big = 0;
      for (const x of data) big = Math.max(big, Math.abs(x));
      if (big > 10) {
        throw new DropsimError(`flow texture: a value of ${fmtG(big)} times the free stream; ` +
          "the air over a surface is at most a few times it (give it per unit free-stream " +
          "speed, |values| <= 10)");
      }
      part._flow = { R, data };
    }
    this._texturesDirty = true;
    part.serial += 1;
  }

  /** Make body ``body`` (its index or name; default the first) deform: ``fn(t)`` returns its
   * vertices at time t (s): 3 numbers a vertex of its file (object space, m, in the order of
   * body.mesh.position and bodyGeometry's position attribute; a vertex the file splits at a
   * seam or a crease is taken from its first copy). Each step then uses the surface as it is
   * at the step's time: its tables made again on the GPU (deform_*.wgsl, as the Python
   * engine's kernels make them), its corners' velocity and acceleration (central
   * differences of fn over the step: inertia and the air relative to the surface) read by
   * the surface step, its BVH refit for the landings. As the Python engine's
   * set_deformation with fit_rigid = false: the body's own frame (rotate, translate, ...)
   * still places it. null makes it rigid again, in its rest shape. A wrong fn throws. */
  setDeformation(fn, body = 0) {
    const part = this.part(body, "setDeformation body");
    if (fn === null || fn === undefined) {
      if (part._deform) this._restShape(part);
      part._deform = null;
      part._reach = null;
      part._shapes = (part._shapes || 0) + 1;
      part.serial += 1;
      return;
    }
    if (typeof fn !== "function") {
      throw new DropsimError(`setDeformation: give a function of time returning the body's ` +
        `vertices, or null, not ${short(fn)}`);
    }
    const t = part.body.tables, info = part.body.info;
    if (!t.deform_fixed || !t.deform_vertex) {
      throw new DropsimError(`${part.name}: the body file has no deforming tables; write it ` +
        "again with `dropsim export-web` (this dropsim writes them)");
    }
    if (!part._deformGpu) part._deformGpu = this._deformSetup(part);
    const d = { fn, part, V: info.vertices, N: part.body.mesh.position.length / 3 };
    this._deformPoints(d, this.time);          // (checked now: a bad fn throws here)
    // its reach over its motion (the kill plane below it), sampled as the Python engine
    // samples a function's: 32 times over 10 s, each through the body's frame then
    let lo = Infinity, hi = -Infinity;
    for (let k = 1; k <= 32; k++) {
      const t = (10 * k) / 32, X = this._deformPoints(d, t), { R, origin } = part.frame(t);
      for (let v = 0; v < d.V; v++) {
        const y = R[3] * X[3 * v] + R[4] * X[3 * v + 1] + R[5] * X[3 * v + 2] + origin[1];
        lo = Math.min(lo, y);
        hi = Math.max(hi, y);
      }
    }
    part._reach = [lo, hi];
    part._deform = d;
    part._shapes = (part._shapes || 0) + 1;
    part.serial += 1;
  }

  /** The atlas's vertices of deformation ``d`` at time t (Float64Array, 3 a vertex). */
  _deformPoints(d, t) {
    const x = d.fn(t), n = 3 * d.N;
    const ok = x && typeof x.length === "number" && x.length === n;
    if (!ok) {
      throw new DropsimError(`setDeformation: fn(${fmtG(t)}) must return body ` +
        `${repr(d.part.name)}'s ${d.N} vertices (${n} numbers: x, y, z of each, object space, ` +
        `in the order of body.mesh.position), not ${x && typeof x.length === "number" ?
          `${x.length} numbers` : short(x)}`);
    }
    const g = d.part._deformGpu;
    const out = new Float64Array(3 * d.V);
    for (let v = 0; v < d.V; v++) {
      const k = 3 * g.first[v];
      for (let j = 0; j < 3; j++) {
        const c = x[k + j];
        if (!(typeof c === "number" && Number.isFinite(c))) {
          throw new DropsimError(`setDeformation: fn(${fmtG(t)}) gave ${short(c)} for vertex ` +
            `${g.first[v]}'s ${"xyz"[j]}: the vertices must be finite numbers (m)`);
        }
        out[3 * v + j] = c;
      }
    }
    return out;
  }

  /** Body ``part``'s update's buffers (deform_*.wgsl's), made once. */
  _deformSetup(part) {
    const t = part.body.tables, V = part.body.info.vertices, F = part.faces;
    const vi = new Int32Array(t.deform_vertex.buffer, t.deform_vertex.byteOffset, t.deform_vertex.length);
    const first = new Int32Array(V).fill(-1);
    vi.forEach((v, k) => { if (first[v] < 0) first[v] = k; });
    if (first.some((k) => k < 0)) {
      throw new DropsimError(`${part.name}: the body file's deform_vertex table misses vertices; ` +
        "write it again with `dropsim export-web`");
    }
    const cos = Math.cos((part.body.info.crease_angle * Math.PI) / 180);
    const H = part.heRows;
    const uni = (n) => this._uniform(32, packWords([n, part.faceOffset, part.heOffset, V],
      [null, null, null, null, cos]));
    if (this.buffers.motion.size < 3 * this._tables.faces.length / 36 * 32) {
      this.buffers.motion.destroy();
      this.buffers.motion = this._storage(3 * (this._tables.faces.length / 36) * 32);
    }
    return { first, fixed: this._filled(t.deform_fixed), csr: this._filled(t.deform_csr),
      hinge: this._filled(t.deform_hinge), points: this._storage(48 * V),
      scratch: this._storage(16 * F), S: this._storage(36 * F), Sc: this._storage(108 * F),
      uF: uni(F), uC: uni(3 * F), uH: uni(Math.max(H, 1)), H,
      fixedInts: new Int32Array(t.deform_fixed.buffer, t.deform_fixed.byteOffset, t.deform_fixed.length),
      // (the body's tree as the file has it: its children, counts and triangles' faces stay,
      // _refit writes the rest)
      nodes: this._tables.bvh_nodes.slice(8 * part.nodeOffset, 8 * (part.nodeOffset + part.nodeRows)),
      tris: this._tables.bvh_tris.slice(12 * part.triOffset, 12 * (part.triOffset + part.triRows)) };
  }

  /** Record body ``part``'s update for the step from now over ``dt`` (its surface at the
   * step's time, its corners' motion by central differences over dt), and refit its BVH. */
  _deformStep(part, run, dt) {
    const d = part._deform, g = part._deformGpu, V = d.V, F = part.faces, q = this.device.queue;
    const Xm = this._deformPoints(d, this.time - dt), X0 = this._deformPoints(d, this.time);
    const Xp = this._deformPoints(d, this.time + dt);
    const pts = new Float32Array(12 * V);
    for (let v = 0; v < V; v++) {
      for (let j = 0; j < 3; j++) {
        const k = 3 * v + j;
        pts[12 * v + j] = X0[k];
        pts[12 * v + 4 + j] = (Xp[k] - Xm[k]) / (2 * dt);
        pts[12 * v + 8 + j] = (Xp[k] - 2 * X0[k] + Xm[k]) / (dt * dt);
      }
    }
    q.writeBuffer(g.points, 0, pts);
    let fastest = 0;
    for (let v = 0; v < V; v++) {
      fastest = Math.max(fastest, Math.hypot(pts[12 * v + 4], pts[12 * v + 5], pts[12 * v + 6]));
    }
    const B = this.buffers;
    run("deform_faces", lineGroups(F), [g.uF, g.points, g.fixed, B.corners, B.faces, B.motion, g.scratch]);
    run("deform_normals", lineGroups(3 * F), [g.uC, g.fixed, g.csr, B.faces, g.scratch, B.corners]);
    run("deform_tensor", lineGroups(F), [g.uF, B.corners, B.faces, g.S]);
    run("deform_average", lineGroups(3 * F), [g.uC, g.fixed, g.csr, B.faces, g.scratch, g.S, g.Sc]);
    run("deform_shape", lineGroups(F), [g.uF, g.Sc, B.faces]);
    if (g.H) run("deform_hinge", lineGroups(g.H), [g.uH, g.points, g.hinge, B.faces, B.hes]);
    this._refit(part, X0);
    if (d.fastest !== fastest) {        // (air.wgsl's table: written again with it)
      d.fastest = fastest;
      const ab = new Float32Array([fastest]);
      q.writeBuffer(B.airBodies, 4 * (AIR_BODY_WORDS * part.index + 21), ab);
    }
  }

  /** Body ``part``'s BVH (bvh.py's layout) with its triangles at X (the atlas's vertices,
   * Float64Array) and its boxes refit bottom up (a node's children come after it), each
   * widened by a float32 ulp as flat_bvh widens them; written to the GPU. */
  _refit(part, X) {
    const g = part._deformGpu, fx = g.fixedInts;
    const nodes = g.nodes, tris = g.tris;
    const ni = new Int32Array(nodes.buffer), ti = new Int32Array(tris.buffer);
    const T = part.triRows, lo = new Float64Array(3 * T), hi = new Float64Array(3 * T);
    for (let k = 0; k < T; k++) {
      const f = ti[12 * k + 3];
      for (let j = 0; j < 3; j++) { lo[3 * k + j] = Infinity; hi[3 * k + j] = -Infinity; }
      for (let c = 0; c < 3; c++) {
        const v = fx[8 * f + c];
        for (let j = 0; j < 3; j++) {
          const x = X[3 * v + j];
          tris[12 * k + 4 * c + j] = x;
          lo[3 * k + j] = Math.min(lo[3 * k + j], x);
          hi[3 * k + j] = Math.max(hi[3 * k + j], x);
        }
      }
    }
    const box = new Float64Array(6 * part.nodeRows);
    for (let k = part.nodeRows - 1; k >= 0; k--) {
      const a = ni[8 * k + 3], count = ni[8 * k + 7];
      const b = box.subarray(6 * k, 6 * k + 6);
      b.set([Infinity, Infinity, Infinity, -Infinity, -Infinity, -Infinity]);
      const take = (l, h, o) => {
        for (let j = 0; j < 3; j++) {
          b[j] = Math.min(b[j], l[o + j]);
          b[3 + j] = Math.max(b[3 + j], h[o + j]);
        }
      };
      if (count > 0) for (let q = a; q < a + count; q++) take(lo, hi, 3 * q);
      else for (const c of [a, a + 1]) take(box, box.subarray(3), 6 * c);
      for (let j = 0; j < 3; j++) {
        nodes[8 * k + j] = nextFloat32(b[j], -1);
        nodes[8 * k + 4 + j] = nextFloat32(b[3 + j], 1);
      }
    }
    const q = this.device.queue;
    q.writeBuffer(this.buffers.nodes, 32 * part.nodeOffset, nodes);
    q.writeBuffer(this.buffers.tris, 48 * part.triOffset, tris);
  }

  /** Body ``part``'s rows of the tables and its BVH back to its rest shape (rigid again). */
  _restShape(part) {
    const t = this._tables, q = this.device.queue, B = this.buffers, F = part.faces;
    const cut = (a, words, from, rows) => a.subarray(words * from, words * (from + rows));
    q.writeBuffer(B.corners, 32 * 3 * part.faceOffset, cut(t.corners, 24, part.faceOffset, F));
    q.writeBuffer(B.faces, 144 * part.faceOffset, cut(t.faces, 36, part.faceOffset, F));
    if (part.heRows) q.writeBuffer(B.hes, 80 * part.heOffset, cut(t.hes, 20, part.heOffset, part.heRows));
    q.writeBuffer(B.nodes, 32 * part.nodeOffset, cut(t.bvh_nodes, 8, part.nodeOffset, part.nodeRows));
    q.writeBuffer(B.tris, 48 * part.triOffset, cut(t.bvh_tris, 12, part.triOffset, part.triRows));
    q.writeBuffer(B.motion, 96 * part.faceOffset, new Float32Array(24 * F));
  }

  /** Whether a body is heated (then no droplet sleeps, as in the Python engine). */
  get _heated() {
    return this.parts.some((q) => q._heat !== null);
  }

  /** surface.wgsl's heat buffer (webgpu/surface.py's heat_table): 5 words a body, then the
   * textures. */
  _uploadTextures() {
    const NB = this.parts.length;
    let n = 5 * NB;
    const at = this.parts.map((q) => {
      const h = n;
      n += q._heat ? q._heat.data.length : 0;
      const f = n;
      n += q._flow ? q._flow.data.length : 0;
      return [h, f];
    });
    const words = new Float32Array(Math.max(n, 4));
    const wi = new Int32Array(words.buffer);
    this.parts.forEach((q, b) => {
      const h = q._heat, f = q._flow, [ho, fo] = at[b];
      if (h) {
        wi[5 * b] = ho + 1;
        wi[5 * b + 1] = h.R;
        words[5 * b + 2] = h.rate;
        words.set(h.data, ho);
      }
      if (f) {
        wi[5 * b + 3] = fo + 1;
        wi[5 * b + 4] = f.R;
        words.set(f.data, fo);
      }
    });
    const buf = this.device.createBuffer({ size: Math.max(16, words.byteLength),
      usage: GPUBufferUsage.STORAGE | GPUBufferUsage.COPY_DST });
    this.device.queue.writeBuffer(buf, 0, words);
    if (this.buffers.heat) this.buffers.heat.destroy();
    this.buffers.heat = buf;
    this._texturesDirty = false;
  }

  /** Add rain (the scene file's [[rain]] keys); returns it (its numberFlux, waterFlux,
   * emitted, emittedMass). */
  addRain(given = {}) {
    const r = new Rain(given, this);
    this.rains.push(r);
    return r;
  }

  /** Stop every rain. */
  clearRain() {
    this.rains = [];
  }

  /** Set one control or parameter: "tilt" [x, z] deg, "rotate" [x, y, z] deg,
   * "translate" [x, y, z] m, "angular_velocity" [x, y, z] rad/s (of body ``body``: its index
   * or name, default the first), "dt" s, or "TABLE.KEY" of the scene file ("material.
   * contact_angle" (of body ``body``), "environment.wind", "surface.evaporation",
   * "water.viscosity"). A wrong value throws with the reason and changes nothing. */
  set(key, value, body = 0) {
    const part = this.part(body, "set body");
    if (key === "tilt") part.tilt = checkVec("tilt", value, 2, 90);
    else if (key === "rotate") part.rotate = checkVec("rotate", value, 3, 1e6);
    else if (key === "translate") part.translate = checkVec("translate", value, 3, 1e6);
    else if (key === "angular_velocity") {
      const w = checkVec("angular_velocity", value, 3, 1e4);
      if (part.keyframes && w.some((x) => x !== 0)) {
        throw new DropsimError("give keyframes or angular_velocity, not both");
      }
      part.spin = w;
    }
    else if (key === "dt") this.dt = checkDt(value);
    else {
      const dot = typeof key === "string" ? key.indexOf(".") : -1;
      const table = dot > 0 ? key.slice(0, dot) : null;
      if (!table || !["water", "material", "surface", "environment"].includes(table)) {
        throw new DropsimError(`unknown control ${repr(key)}: one of tilt, rotate, translate, ` +
          "angular_velocity, dt or TABLE.KEY with TABLE one of water, material, surface, environment");
      }
      const name = key.slice(dot + 1);
      if (table === "material") {
        const given = { ...part._givenMaterial, [name]: value };
        part.material = makeParams("material", given);
        part._givenMaterial = given;
        part.serial += 1;
        return;
      }
      const given = { ...this._given[table], [name]: value };
      const next = makeParams(table, given);
      this[table] = next;
      this._given[table] = given;
      for (const q of this.parts) q.serial += 1;
      return;
    }
    part.serial += 1;            // wakes the sleeping droplets: their forces may have changed
  }

  /** The rotation (world from object, row-major) of body ``body`` (default the first) at
   * time ``t``: the spin, the tilt (about world x, then z), the scene's rotation (or its
   * keyframes'). */
  rotation(t = this.time, body = 0) {
    return this.part(body).frame(t).R;
  }

  /** The frame of body ``body`` (its index or name; default the first) at time ``t``: {R
   * (world from object, row-major), origin (m)}: the keyframes' (linear in the origin, the
   * short way in the rotation, held before the first key and after the last;
   * geometry/transforms.py's Keyframes), or the spin about the origin at translate plus
   * velocity t; the tilt (about world x, then z) after either. */
  frame(t = this.time, body = 0) {
    return this.part(body).frame(t);
  }

  /** The motion of body ``body`` (default the first) at ``t`` over a step ``dt``
   * (world/BodyMotion.motion): {R, origin, velocity, acceleration, omega, alpha}, world
   * axes; central differences over dt of the origin, and of the rotation for keyframes (a
   * spin's own angular velocity otherwise). */
  motion(t, dt, body = 0) {
    return this.part(body).motion(t, dt);
  }

  /** The first body's placement and motion (a simulation of one: set them with set()). */
  get tilt() { return this.parts[0].tilt; }
  get rotate() { return this.parts[0].rotate; }
  get translate() { return this.parts[0].translate; }
  get spin() { return this.parts[0].spin; }
  get velocity() { return this.parts[0].velocity; }
  get keyframes() { return this.parts[0].keyframes; }

  /** Lowest and highest world y of the bodies now (a moving one: its place at t = 0 and the
   * sphere about it; a spinning one: its bounding sphere's). */
  heightRange() {
    let lo = Infinity, hi = -Infinity;
    for (const q of this.parts) {
      const [a, b] = q.heightRange(this.time);
      lo = Math.min(lo, a);
      hi = Math.max(hi, b);
    }
    return [lo, hi];
  }

  /** World height below which air drops are lost (environment.kill_plane, or just below the
   * lowest body, as the Python engine chooses it). */
  killHeight() {
    if (this.environment.kill_plane !== null) return this.environment.kill_plane;
    // (made again only when a body's placement or motion changes, as the Python engine
    // keys it: not every step's walk over every vertex)
    const key = JSON.stringify(this.parts.map((q) => [q.rotate, q.tilt, q.translate, q.spin,
      q.velocity, q.keyframes && q.keyframes.given, q._shapes || 0]));
    if (this._killKey !== key) {
      const [lo, hi] = this.heightRange();
      this._kill = lo - Math.max(0.01, 0.05 * (hi - lo));
      this._killKey = key;
    }
    return this._kill;
  }

  /** The face of body ``body`` (its own index; default the first body) whose atlas triangle
   * holds ``uv``, or -1. */
  locate(uv, body = 0) {
    return this.part(body).locate(uv);
  }

  _queue(slot, mass) {
    this.pending.push(slot);
    this.added += mass;
    const id = this.nextId;
    new Int32Array(slot.buffer)[22] = id;
    this.nextId += 1;
    return id;
  }

  /** Put droplets on a body: ``drops`` a list of {uv: [u, v], mass (kg), body (optional: its
   * index or name, default the first), face (optional, the body's own face index: it is found
   * from uv), velocity (optional)}; they join the pool at the next step. Returns their ids. */
  addDroplets(drops) {
    if (!Array.isArray(drops)) throw new DropsimError("addDroplets: give a list of {uv, mass} (body, face, velocity optional)");
    const made = drops.map((d, k) => {
      const uv = checkVec(`droplet ${k} uv`, d && d.uv, 2);
      const part = d.body === undefined ? this.parts[0] : this.part(d.body, `droplet ${k} body`);
      const c = part._corners;
      const m = d.mass;
      if (!isNumber(m) || !Number.isFinite(m) || !(m > 0)) {
        throw new DropsimError(`droplet ${k}: mass=${short(m)}: droplet mass must be positive and finite (kg)`);
      }
      const vel = d.velocity === undefined ? [0, 0, 0] :
        checkVec(`droplet ${k} velocity`, d.velocity, 3, 1e4);
      const f = d.face === undefined ? part.locate(uv) : d.face;
      if (!Number.isInteger(f) || f < 0 || f >= part.faces) {
        throw new DropsimError(`droplet ${k}: uv ${repr(uv)} is not on the surface of body ` +
          `${repr(part.name)} (uv points must fall inside the atlas's triangles)`);
      }
      const o = 24 * f;
      const [l0, l1, l2] = faceBary(c, f, uv) || [NaN, NaN, NaN];
      const s = new Float32Array(SLOT_WORDS);
      const si = new Int32Array(s.buffer);
      si[0] = PHASE.SURFACE;
      si[1] = part.faceOffset + f;
      s[4] = uv[0];
      s[5] = uv[1];
      for (let j = 0; j < 3; j++) s[12 + j] = l0 * c[o + j] + l1 * c[o + 8 + j] + l2 * c[o + 16 + j];
      s[15] = m;
      s[6] = vel[0];
      s[7] = vel[1];
      s[8] = vel[2];
      return [s, m];
    });
    return made.map(([s, m]) => this._queue(s, m));     // (all checked before any is queued)
  }

  /** Put droplets in the air: {position: world [x, y, z] m, velocity: world m/s, mass kg}
   * each; they join the pool at the next step. Returns their ids. */
  addAirDroplets(drops) {
    if (!Array.isArray(drops)) throw new DropsimError("addAirDroplets: give a list of {position, velocity, mass}");
    const made = drops.map((d, k) => {
      const x = checkVec(`air droplet ${k} position`, d && d.position, 3);
      const v = checkVec(`air droplet ${k} velocity`, d.velocity === undefined ? [0, 0, 0] : d.velocity, 3);
      if (!isNumber(d.mass) || !Number.isFinite(d.mass) || !(d.mass > 0)) {
        throw new DropsimError(`air droplet ${k}: mass=${short(d.mass)}: droplet mass must be positive and finite (kg)`);
      }
      return [airSlot(x, v, d.mass), d.mass];
    });
    return made.map(([s, m]) => this._queue(s, m));
  }

  _writeStep(n) {
    const sp = stepParams(this.surface, this.water, this.environment, this.dt, this._heated);
    if (this._texturesDirty) this._uploadTextures();
    const words = new ArrayBuffer(112);
    const f = new Float32Array(words), i = new Int32Array(words), u = new Uint32Array(words);
    STEP.forEach((name, k) => { if (INTS.has(name)) i[k] = sp[name]; else f[k] = sp[name]; });
    u[24] = n;
    f[25] = sp.boundary_layer;
    f[26] = sp.lift_ratio;
    const q = this.device.queue;
    q.writeBuffer(this.buffers.step, 0, words);
    q.writeBuffer(this.buffers.n, 0, new Uint32Array([n, 0, 0, 0]));
    const env = this.environment;
    const gust = Math.sin((2 * Math.PI * this.time) / env.gust_period);
    const wind = env.wind.map((w, k) => w + env.gust[k] * gust);
    const NB = this.parts.length;
    const rows = new Float32Array(NB * BODY_WORDS), ab = new Float32Array(NB * AIR_BODY_WORDS);
    const abi = new Int32Array(ab.buffer);
    for (const part of this.parts) {
      const mo = part.motion(this.time, this.dt);
      const R = mo.R;
      // the drops ride with the body: gravity less its acceleration, the wind less its velocity
      const g = env.gravity.map((x, i) => x - mo.acceleration[i]);
      const air = wind.map((x, i) => x - mo.velocity[i]);
      // (a frame that changed wakes its sleepers, as the Python engine's body-frame stage does)
      const key = JSON.stringify([R, mo.origin, mo.velocity, g, air, mo.omega, mo.alpha]);
      if (part._frameKey !== null && key !== part._frameKey) part.serial += 1;
      part._frameKey = key;
      // (a deforming body changes every step: its droplets never sleep, and surface.wgsl
      // reads its corners' motion)
      if (part._deform) part.serial += 1;
      rows.set(bodyRow(part.material, R, mo.origin, g, air, mo.omega, part.serial, mo.alpha,
        mo.velocity), BODY_WORDS * part.index);
      rows[BODY_WORDS * part.index + 37] = part._deform ? 1 : 0;
      const o = AIR_BODY_WORDS * part.index;
      ab.set(R, o);
      ab.set(mo.origin, o + 9);
      ab.set(mo.velocity, o + 12);
      ab.set(mo.omega, o + 15);
      abi[o + 18] = part.faceOffset;
      abi[o + 19] = part.nodeOffset;
      abi[o + 20] = part.triOffset;
      ab[o + 21] = part._deform ? part._deform.fastest || 0 : 0;  // (its fastest vertex, m/s)
    }
    q.writeBuffer(this.buffers.bodies, 0, rows);
    q.writeBuffer(this.buffers.airBodies, 0, ab);
    const a = new ArrayBuffer(80);
    const af = new Float32Array(a), ai = new Int32Array(a), au = new Uint32Array(a);
    const B = env.bounds;
    af.set([this.dt, this.water.density, this.water.air_density, this.water.air_viscosity,
      ...env.gravity, ...wind], 0);
    ai[10] = choiceCode("environment", "drag_law", env.drag_law);
    af[11] = this.killHeight();
    af.set([-B, -B, -B, B, B, B], 12);
    ai[18] = NB;
    au[19] = n;
    q.writeBuffer(this.buffers.air, 0, a);
  }

  _bind(name, buffers) {
    const p = this.programs[name];
    return this.device.createBindGroup({
      layout: p.getBindGroupLayout(0),
      entries: buffers.map((b, k) => ({ binding: k,
        resource: typeof GPUTextureView !== "undefined" && b instanceof GPUTextureView ? b : { buffer: b } })),
    });
  }

  /** A function recording one dispatch of a program by name, its buffers bound in order,
   * into the compute pass ``at()`` gives (the caller's current one). */
  _runner(at) {
    return (name, groups, buffers) => {
      const pass = at();
      pass.setPipeline(this.programs[name]);
      pass.setBindGroup(0, this._bind(name, buffers));
      pass.dispatchWorkgroups(...groups);
    };
  }

  /** A storage buffer (read, written, copied) of ``bytes``, at least 16. */
  _storage(bytes) {
    return this.device.createBuffer({ size: Math.max(16, bytes),
      usage: GPUBufferUsage.STORAGE | GPUBufferUsage.COPY_DST | GPUBufferUsage.COPY_SRC });
  }

  /** A storage buffer holding ``data`` (a typed array or an ArrayBuffer). */
  _filled(data) {
    const b = this._storage(data.byteLength);
    this.device.queue.writeBuffer(b, 0, data);
    return b;
  }

  /** A uniform buffer of ``bytes``, holding ``data`` when given. */
  _uniform(bytes, data = null) {
    const b = this.device.createBuffer({ size: bytes, usage: GPUBufferUsage.UNIFORM | GPUBufferUsage.COPY_DST });
    if (data) this.device.queue.writeBuffer(b, 0, data);
    return b;
  }

  /** Put the drops added since the last step into the pool now (a step does it first). */
  flush() {
    const B = this.buffers;
    const q = this.device.queue;
    while (this.pending.length) {
      const k = Math.min(this.pending.length, INCOMING);
      const data = new Float32Array(k * SLOT_WORDS);
      this.pending.slice(0, k).forEach((s, j) => data.set(s, j * SLOT_WORDS));
      this.pending = this.pending.slice(k);
      q.writeBuffer(B.incoming, 0, data);
      q.writeBuffer(B.emit, 0, new Uint32Array([k, this.capacity, 0, 0]));
      const enc = this.device.createCommandEncoder();
      const pass = enc.beginComputePass();
      pass.setPipeline(this.programs.emit);
      pass.setBindGroup(0, this._bind("emit", [B.emit, B.incoming, B.slots, B.free, B.counters]));
      pass.dispatchWorkgroups(...lineGroups(k));
      pass.setPipeline(this.programs.emit_commit);
      pass.setBindGroup(0, this._bind("emit_commit", [B.emit, B.counters]));
      pass.dispatchWorkgroups(1);
      pass.end();
      q.submit([enc.finish()]);
      this.bound = Math.min(this.capacity, this.bound + k);
    }
  }

  /** One step of ``dt`` seconds (the simulation's fixed step unless given): new drops and
   * rain into the pool, the air step and landings, the surface step. */
  step(dt = this.dt) {
    checkDt(dt);
    const keep = this.dt;
    this.dt = dt;
    for (const r of this.rains) {
      for (const d of r.emit(this.time, dt, this.environment, this.water.density)) {
        this._queue(airSlot(d.x, d.v, d.m), d.m);
      }
    }
    for (const e of [...this.emitters, ...this.sources]) {
      const made = e.emit(this.time, dt);
      if (!made.length) continue;
      if (e.air) for (const d of made) this._queue(airSlot(d.x, d.v, d.m), d.m);
      else this.addDroplets(made);
    }
    this.flush();
    const B = this.buffers;
    const q = this.device.queue;
    const trails = this.surface.trail_subdivision > 0;
    // (trail droplets are laid on the GPU, above the high-water mark once the free stack is
    // used up: the steps then run over every slot, as the host cannot know the mark)
    if (trails) this.bound = this.capacity;
    this._writeStep(this.bound);
    this.dt = keep;
    const wipe = this.wipers.length ? this._wipeTable(dt) : false;
    if (wipe) {
      q.writeBuffer(B.wipers, 0, wipe);
      const u = new ArrayBuffer(32), ui = new Int32Array(u), uf = new Float32Array(u);
      ui[0] = this.bound; ui[1] = this.wipers.length;
      ui[2] = choiceCode("surface", "seam_mode", this.surface.seam_mode);
      ui[3] = this.surface.max_walk;
      uf[4] = this.water.density; uf[5] = this.surface.min_mass;
      ui[6] = choiceCode("surface", "radius_law", this.surface.radius_law);
      uf[7] = this.surface.paper_radius_per_mass;
      q.writeBuffer(B.uWipe, 0, u);
    }
    const enc = this.device.createCommandEncoder();
    let pass = enc.beginComputePass();
    const run = this._runner(() => pass);
    for (const part of this.parts) if (part._deform) this._deformStep(part, run, dt);
    const g = lineGroups(this.bound);
    run("air_gather", g, [B.n, B.slots, B.drops]);
    run("air", g, [B.air, B.drops, B.airBodies, B.nodes, B.tris, B.hits, B.motion]);
    run("air_events", g, [B.n, B.slots, B.drops, B.hits, B.airBodies, B.corners, B.ledger, B.free, B.counters]);
    run("surface", g, [B.step, B.corners, B.faces, B.hes, B.bodies, B.slots, B.outs, B.motion,
                       B.heat]);
    run("surface_events", g, [B.n, B.slots, B.outs, B.ledger, B.free, B.counters]);
    if (trails) {
      pass.end();
      this._trails(enc);
      pass = enc.beginComputePass();
    }
    if (wipe) {
      run("wipe", g, [B.uWipe, B.corners, B.faces, B.hes, B.bodies, B.slots, B.wipeOuts, B.wipers,
        B.motion]);
      run("wipe_events", g, [B.n, B.slots, B.wipeOuts, B.ledger, B.free, B.counters]);
    }
    pass.end();
    const sp = this.surface;
    if (sp.coalescence && this.steps % sp.coalesce_every === 0) this._coalesce(enc, dt);
    q.submit([enc.finish()]);
    this.time += dt;
    this.steps += 1;
  }

  /** Record laying trails (webgpu/trails.py: trails.wgsl's places; the requests gathered,
   * the slots taken and the mass moved on the GPU: trail_gather.wgsl, count_uniform.wgsl,
   * trail_lay.wgsl, emit_commit.wgsl) into ``enc`` after the surface step's events. */
  _trails(enc) {
    const q = this.device.queue, sp = this.surface, C = this.capacity;
    if (!this._tr) {
      const storage = (bytes) => this._storage(bytes), uni = (bytes) => this._uniform(bytes);
      const R = Math.min(C, MAX_TRAIL_REQUESTS);
      this._tr = { R, reqs: storage(R * 48), places: storage(R * 64 * 32), tally: storage(16),
        given: storage(64), made: storage(64), uTrails: uni(32), uGather: uni(16),
        uLay: uni(16), uCommit: uni(16) };
    }
    const T = this._tr, B = this.buffers, R = T.R;
    const _ = null;
    q.writeBuffer(T.given, 0, packWords([R, choiceCode("surface", "seam_mode", sp.seam_mode),
      sp.max_walk, choiceCode("surface", "radius_law", sp.radius_law), _, _, _, _, _, _, _, _, _, _,
      _, _], [_, _, _, _, sp.paper_radius_per_mass, this.water.density, sp.trail_spacing, 0]));
    q.writeBuffer(T.uGather, 0, new Uint32Array([this.bound, R, 0, 0]));
    q.writeBuffer(T.uLay, 0, packWords([R, C, _, TRAIL_ID_BASE], [_, _, sp.trail_mass_fraction]));
    // (emit_commit.wgsl moves the stack's top and the mark after the slots taken: its k is
    // the tally's word 2, copied into its uniform on the GPU)
    q.writeBuffer(T.uCommit, 0, new Uint32Array([0, C, 0, 0]));
    enc.clearBuffer(T.tally);
    let pass;
    const run = this._runner(() => pass);
    pass = enc.beginComputePass();
    run("trail_gather", lineGroups(this.bound), [T.uGather, B.slots, B.outs, T.reqs, T.tally]);
    run("count_uniform", [1, 1, 1], [T.given, T.tally, T.made]);
    pass.end();
    enc.copyBufferToBuffer(T.made, 0, T.uTrails, 0, 32);
    pass = enc.beginComputePass();
    run("trails", lineGroups(R), [T.uTrails, B.corners, B.faces, B.hes, B.bodies, T.reqs, T.places]);
    run("trail_lay", lineGroups(R), [T.uLay, T.reqs, T.places, B.slots, B.free, B.counters, T.tally]);
    pass.end();
    enc.copyBufferToBuffer(T.tally, 8, T.uCommit, 0, 4);
    pass = enc.beginComputePass();
    run("emit_commit", [1, 1, 1], [T.uCommit, B.counters]);
    pass.end();
  }

  _coalesceSetup() {
    if (this._co) return this._co;
    const C = this.capacity;
    const storage = (bytes) => this._storage(bytes), uni = (bytes) => this._uniform(bytes);
    const grid = (dim) => {          // webgpu/grid.py's Grid, with its scan's levels
      const cells = dim ** 3, levels = [];
      for (let n = cells; ; n = Math.ceil(n / SCAN_BLOCK)) {
        const blocks = Math.ceil(n / SCAN_BLOCK);
        levels.push({ n, blocks, u: this._uniform(16, new Uint32Array([n, 0, 0, 0])),
          sums: storage(blocks * 4) });
        if (blocks <= 1) break;
      }
      return { dim, cells, levels, u: uni(16), counts: storage(cells * 4),
        starts: storage(cells * 4), fill: storage(cells * 4), cellOf: storage(C * 4),
        sorted: storage(C * 4), scattered: storage(C * 4) };
    };
    this._co = {
      points: storage(C * 16), groups: storage(C * 4), partner: storage(2 * C * 4),
      merged: storage(C * 4), aMax: storage(4), fast: storage((C + 1) * 4),
      fastPoints: storage(C * 16), fastGroups: storage(C * 4), ext: storage(4),
      claimMet: storage(C * 4), claimSlot: storage(C * 4), claimed: storage(C * 4),
      given: storage(SETUP_WORDS * 4), made: storage(SETUP_WORDS * 4),
      grids: {}, grid,
      uPoints: uni(16), uPartners: uni(48), uFast: uni(16), uFastPartners: uni(32),
      uClaim: [0, 1, 2].map(() => uni(16)), uMerge: uni(16),
    };
    return this._co;
  }

  /** Record coalescence (webgpu/coalesce.py's Coalesce.run, with its host's part on the GPU:
   * the grids' cells from the largest contact radius and the widest path,
   * coalesce_setup.wgsl; the slots merged away freed, coalesce_free.wgsl) into ``enc`` after
   * the step's other programs. */
  _coalesce(enc, dt) {
    const K = this._coalesceSetup(), B = this.buffers, q = this.device.queue, sp = this.surface;
    const n = this.bound, C = this.capacity;
    const interval = dt * sp.coalesce_every, sweep = sp.swept_merge ? interval : 0;
    const rl = choiceCode("surface", "radius_law", sp.radius_law);
    const md = sp.merge_distance;
    q.writeBuffer(K.uPoints, 0, packWords([n, rl], [null, null, sp.paper_radius_per_mass,
      this.water.density]));
    // the grids' sizes from the slots searched (cells about as many as drops, 8 to 64 a
    // side: on a small pool a 64^3 grid's clearing and scan would cost more than the search)
    let D = 8;
    while (D < COALESCE_DIM && D * D * D < n) D *= 2;
    const F = Math.max(4, D / 2);
    for (const dim of [D, F]) if (!K.grids[dim]) K.grids[dim] = K.grid(dim);
    const G = K.grids[D], FG = K.grids[F];
    const _ = null;
    // (coalesce_setup.wgsl's words: the four uniforms with cells and a_max left 0)
    q.writeBuffer(K.given, 0, packWords(
      [n, D, _, 0, n, D, _, _, _, _, _, _, _, _, C, 0, n, F, _, 0, n, C, _, _, F, _, 0, 0],
      [_, _, 0, _, _, _, 0, sp.attraction, md, interval, this.water.surface_tension,
        this.water.viscosity, 0, sweep, _, _, _, _, 0, _, _, _, sweep, md, _, 0]));
    q.writeBuffer(K.uFast, 0, packWords([n, _, _, 0], [_, sweep, md]));
    K.uClaim.forEach((u, mode) => q.writeBuffer(u, 0, new Uint32Array([n, mode, C, 0])));
    q.writeBuffer(K.uMerge, 0, packWords([n, choiceCode("surface", "seam_mode", sp.seam_mode),
      sp.max_walk, 0], []));
    for (const b of [K.aMax, K.merged, K.fast, K.ext, K.claimMet, K.claimSlot, G.counts, G.fill,
      FG.counts, FG.fill]) {
      enc.clearBuffer(b);
    }
    const g = lineGroups(n);
    let pass;
    const run = this._runner(() => pass);
    const build = (G, points, groups) => {      // (webgpu/grid.py's Grid.build)
      pass = enc.beginComputePass();
      run("grid_count", g, [G.u, points, groups, G.counts, G.cellOf]);
      pass.end();
      enc.copyBufferToBuffer(G.counts, 0, G.starts, 0, 4 * G.cells);
      pass = enc.beginComputePass();
      const data = [G.starts, ...G.levels.slice(0, -1).map((l) => l.sums)];
      G.levels.forEach((l, k) => run("scan_block", [l.blocks, 1, 1], [l.u, data[k], l.sums]));
      for (let k = G.levels.length - 2; k >= 0; k--) {
        const l = G.levels[k];
        run("scan_add", [l.blocks, 1, 1], [l.u, data[k], l.sums]);
      }
      run("grid_scatter", g, [B.n, G.cellOf, G.starts, G.fill, G.scattered]);
      run("grid_rank", g, [B.n, G.cellOf, G.starts, G.counts, G.scattered, G.sorted]);
    };
    pass = enc.beginComputePass();
    run("coalesce_points", g, [K.uPoints, B.slots, B.faces, B.bodies, K.points, K.groups, K.aMax]);
    if (sweep > 0) {
      run("coalesce_fast", g, [K.uFast, B.slots, K.points, K.groups, K.fast, K.fastPoints,
        K.fastGroups, K.ext]);
    }
    run("coalesce_setup", [1, 1, 1], [K.given, K.aMax, K.ext, K.made]);
    pass.end();
    enc.copyBufferToBuffer(K.made, 0, G.u, 0, 16);
    enc.copyBufferToBuffer(K.made, 16, K.uPartners, 0, 48);
    enc.copyBufferToBuffer(K.made, 64, FG.u, 0, 16);
    enc.copyBufferToBuffer(K.made, 80, K.uFastPartners, 0, 32);
    build(G, K.points, K.groups);
    run("coalesce_partners", g, [K.uPartners, B.slots, K.points, K.groups, B.bodies, G.starts,
      G.counts, G.sorted, K.partner]);
    let partner = K.partner;
    if (sweep > 0) {
      pass.end();
      build(FG, K.fastPoints, K.fastGroups);
      run("coalesce_fast_partners", g, [K.uFastPartners, B.slots, K.points, K.groups, FG.starts,
        FG.counts, FG.sorted, K.partner]);
      for (const u of K.uClaim) run("coalesce_claim", g, [u, K.partner, K.claimMet, K.claimSlot, K.claimed]);
      partner = K.claimed;
    }
    run("coalesce_merge", g, [K.uMerge, B.corners, B.faces, B.hes, B.slots, K.points, partner,
      K.merged]);
    run("coalesce_free", g, [B.n, K.merged, B.free, B.counters]);
    pass.end();
  }

  /** Advance by ``seconds`` of wall time in fixed steps (the display rate does not change
   * the physics): runs the whole steps due, at most ``maxStepsPerFrame``; returns their count.
   * A negative time counts as 0 (an animation frame's timestamp can precede a clock read
   * just before it). While the GPU has not finished the steps of the last call it runs none
   * (returns 0; the time is kept, up to ``maxStepsPerFrame`` steps): on a GPU slower than
   * the display the simulation runs behind real time instead of queueing work without end
   * (which stalls the page's drawing behind it). */
  advance(seconds) {
    if (!isNumber(seconds) || !Number.isFinite(seconds)) {
      throw new DropsimError(`advance(${short(seconds)}): give the seconds since the last frame`);
    }
    this.accumulator = Math.min(this.accumulator + Math.max(seconds, 0), this.maxSteps * this.dt);
    if (this._stepping) return 0;
    let k = 0;
    while (this.accumulator >= this.dt && k < this.maxSteps) {
      this.step();
      this.accumulator -= this.dt;
      k += 1;
    }
    if (k > 0) {
      this._stepping = true;
      const done = () => { this._stepping = false; };
      this.device.queue.onSubmittedWorkDone().then(done, done);
    }
    return k;
  }

  async _read(buffer, bytes) {
    const d = this.device;
    const size = Math.max(16, Math.ceil(bytes / 4) * 4);
    const st = d.createBuffer({ size, usage: GPUBufferUsage.COPY_DST | GPUBufferUsage.MAP_READ });
    const enc = d.createCommandEncoder();
    enc.copyBufferToBuffer(buffer, 0, st, 0, size);
    d.queue.submit([enc.finish()]);
    await st.mapAsync(GPUMapMode.READ);
    const out = st.getMappedRange().slice(0, bytes);
    st.unmap();
    st.destroy();
    return out;
  }

  /** Body ``part``'s maps' buffers (made at the first paint), and the drops packed for the
   * splat, which the bodies share. */
  _mapsSetup(part) {
    const d = this.device, U = GPUBufferUsage;
    const storage = (bytes) => d.createBuffer({ size: Math.max(16, bytes), usage: U.STORAGE | U.COPY_DST | U.COPY_SRC });
    if (!this._packed) {
      // (the drops as the splat reads them, this paint's and the last's for the strokes)
      this._packed = { drops: storage(this.capacity * 8 * 4), prev: storage(this.capacity * 8 * 4),
        uN: d.createBuffer({ size: 16, usage: U.UNIFORM | U.COPY_DST }) };
    }
    if (part._maps) return part._maps;
    const body = part.body, t = body.tables;
    if (!t.map_texel) {
      throw new DropsimError(`${body.name}: the body file has no map tables; write it again ` +
        "with `dropsim export-web` (this dropsim writes them)");
    }
    const R = body.info.resolution;
    const buf = (data) => {
      const b = d.createBuffer({ size: Math.max(16, data.byteLength), usage: U.STORAGE | U.COPY_DST });
      d.queue.writeBuffer(b, 0, data);
      return b;
    };
    const gutter = new Int32Array(t.map_gutter.buffer, t.map_gutter.byteOffset, R * R);
    const texel = new Int32Array(t.map_texel.buffer, t.map_texel.byteOffset, 2 * R * R);
    const uni = (words) => d.createBuffer({ size: words * 4, usage: U.UNIFORM | U.COPY_DST });
    part._maps = {
      R, texel: buf(texel), face: buf(t.map_face), he: buf(t.map_he), gutter: buf(gutter),
      valid: buf(Int32Array.from(gutter, (x) => (x >= 0 ? 1 : 0))),
      island: buf(texel.slice(0, R * R)), G: buf(t.map_G),
      raw: storage(2 * R * R * 4), filled: storage(2 * R * R * 4), normal: storage(3 * R * R * 4),
      uSplat: uni(16), uClear: uni(4), uRes: uni(4), uNormal: uni(4),
      // the wetness (two buffers, swapped each paint), the strokes' erf table
      wet: [storage(R * R * 4), storage(R * R * 4)], cur: 0,
      erf: buf(Float32Array.from(ERF_TABLE)), uStrokes: uni(16), uAge: uni(4), paintedAt: null,
    };
    return part._maps;
  }

  /** Draw the maps of the droplets on the surface now, on the GPU, for every body (splat.wgsl
   * with the scene file's [maps] profile; the liquid bridges with [maps] bridge: blur.wgsl,
   * morph_widen.wgsl, morph_rows.wgsl, bridge_mix.wgsl, as the Python engine draws them; the
   * gutter filled from the partner islands, normals.wgsl) and the wetness (aged by the
   * simulated time since the last paint with [maps] wetness_half_life, the wet strokes of the
   * drops that moved since, the wipers' blades over it since the last paint, at least the
   * coverage: wet_age.wgsl, strokes.wgsl, wipe_wet.wgsl, wet_over.wgsl): the buffers of
   * :meth:`mapBuffersOf` hold them after it. */
  paint() {
    for (const part of this.parts) this._mapsSetup(part);
    const P = this._packed, q = this.device.queue, B = this.buffers;
    q.writeBuffer(P.uN, 0, new Uint32Array([this.bound, 0, 0, 0]));
    const enc = this.device.createCommandEncoder(), pass = enc.beginComputePass();
    const run = this._runner(() => pass);
    run("pack_drops", lineGroups(this.bound), [P.uN, B.slots, P.drops, B.faces]);
    for (const part of this.parts) this._paintBody(part, run);
    const T = this._tex;
    if (T) {          // (textures(): the droplets as textures, in the world by their bodies)
      const fr = new Float32Array(16 * this.parts.length);
      for (const part of this.parts) {
        const { R: Rf, origin } = part.frame(this.time);
        const th = (part.material.contact_angle * Math.PI) / 180, c = Math.cos(th);
        fr.set([Rf[0], Rf[1], Rf[2], Math.sin(th), Rf[3], Rf[4], Rf[5],
          (Math.PI * (2 - 3 * c + c ** 3)) / 3, Rf[6], Rf[7], Rf[8], 0, ...origin, 0], 16 * part.index);
      }
      q.writeBuffer(T.frames, 0, fr);
      q.writeBuffer(T.uDrops, 0, packWords([this.bound, T.width], [null, null, this.water.density]));
      run("drop_texture", lineGroups(this.bound), [T.uDrops, B.slots, T.dropsView, B.faces,
        T.normalsView, T.frames]);
    }
    pass.end();
    enc.copyBufferToBuffer(P.drops, 0, P.prev, 0, this.capacity * 8 * 4);
    const hw = T && !this._hwPending ? this._hwStage() : null;
    if (hw) enc.copyBufferToBuffer(B.counters, 4, hw, 0, 4);   // (the high-water mark)
    q.submit([enc.finish()]);
    if (hw) {
      this._hwPending = true;
      hw.mapAsync(GPUMapMode.READ).then(() => {
        this._hwSeen = new Uint32Array(hw.getMappedRange())[0];
        hw.unmap();
      }, () => {}).finally(() => { this._hwPending = false; });
    }
  }

  /** Record body ``part``'s maps into the paint's pass (``run``). */
  _paintBody(part, run) {
    const M = part._maps, R = M.R, q = this.device.queue, mat = part.material, P = this._packed;
    const th = (mat.contact_angle * Math.PI) / 180, c = Math.cos(th);
    const u = new ArrayBuffer(64), f = new Float32Array(u), i = new Int32Array(u);
    i.set([R, part.faces, part.faceOffset, this.bound], 0);
    f.set([this.water.density, (Math.PI * (2 - 3 * c + c ** 3)) / 3, Math.sin(th), c], 4);
    i[8] = choiceCode("surface", "radius_law", this.surface.radius_law);
    f[9] = this.surface.paper_radius_per_mass;
    i[10] = choiceCode("maps", "profile", this.maps.profile);
    i[11] = PHASE.SURFACE;
    // sliding drops' stretched footprints (maps/splat.py's drop_shape): the stretch, and the
    // Cox-Voinov corner speed theta_r^3 / (9 ln(L/l)) gamma / eta with ln(L/l) = 10
    f[12] = this.maps.elongation - 1;
    f[13] = ((mat.receding_angle * Math.PI) / 180) ** 3 / 90 *
      this.water.surface_tension / this.water.viscosity;
    q.writeBuffer(M.uSplat, 0, u);
    q.writeBuffer(M.uClear, 0, new Uint32Array([2 * R * R, 0, 0, 0]));
    q.writeBuffer(M.uRes, 0, new Int32Array([R, 0, 0, 0]));
    const un = new ArrayBuffer(16);
    new Int32Array(un).set([R, 1], 0);
    new Float32Array(un)[2] = this.maps.normal_strength;
    q.writeBuffer(M.uNormal, 0, un);
    const t = Math.ceil(R / 8);
    run("clear", lineGroups(2 * R * R), [M.uClear, M.raw]);
    run("splat", lineGroups(this.bound), [M.uSplat, M.texel, M.face, M.he, P.drops, M.raw]);
    const br = this._bridgeSetup(part);
    if (br) {         // (webgpu/maps.py's MapPasses.run_raw: the liquid bridges)
      run("gutter_fill", [t, t, 2], [M.uRes, M.raw, M.gutter, br.g]);
      run("blur", [t, t, 2], [br.uBlur[0], br.g, br.w, br.tmp]);
      run("blur", [t, t, 2], [br.uBlur[1], br.tmp, br.w, br.blurred]);
      let x = br.g, k = 0;
      for (const erode of [0, 1]) {     // dilation by each disc, then erosion by each
        for (const disc of br.discs) {
          const y = br.spare[k % 2];
          let runs = x;               // (webgpu/maps.py's run_morph: disc_plan's steps)
          for (const st of disc.steps[erode]) {
            if (st.dys) {
              run("morph_rows", [t, t, 2], [st.u, runs, st.dys, y]);
            } else {
              const wider = br.wide[runs === br.wide[0] ? 1 : 0];
              run("morph_widen", [t, t, 2], [st.u, runs, wider]);
              runs = wider;
            }
          }
          x = y;
          k += 1;
        }
      }
      run("bridge_mix", [t, t, 1], [br.uMix, M.raw, br.blurred, x, br.on, br.out]);
    }
    run("gutter_fill", [t, t, 2], [M.uRes, br ? br.out : M.raw, M.gutter, M.filled]);
    run("normals", [t, t, 1], [M.uNormal, M.filled, M.valid, M.island, M.G, M.normal]);
    // the wetness (maps/painter.py): aged by the time since the last paint, the strokes of
    // the drops that moved since, at least the coverage, its gutter at least its partner's
    const dtFrame = M.paintedAt === null ? 0 : this.time - M.paintedAt;
    const wipes = dtFrame > 0 ? this._wetWipes(part, M.paintedAt, this.time) : [];
    M.paintedAt = this.time;
    const hl = this.maps.wetness_half_life;
    const factor = dtFrame > 0 ? Math.fround(hl > 0 ? 0.5 ** (dtFrame / hl) : 0) : 1;
    const ua = new ArrayBuffer(16);
    new Uint32Array(ua)[0] = R * R;
    new Float32Array(ua)[1] = factor;
    q.writeBuffer(M.uAge, 0, ua);
    const us = u.slice(0, 64), usi = new Int32Array(us);
    usi[10] = PHASE.SURFACE;
    usi[11] = 0;
    q.writeBuffer(M.uStrokes, 0, us);
    const wet = M.wet[M.cur], next = M.wet[1 - M.cur];
    run("wet_age", lineGroups(R * R), [M.uAge, wet]);
    run("strokes", lineGroups(this.bound), [M.uStrokes, M.texel, M.face, P.drops, P.prev, M.erf,
      wet]);
    for (const [band, bu] of wipes) {   // (the wipers' blades over the wetness)
      run("wipe_wet", lineGroups(band.n), [bu, band.texel, band.psi, band.residual, wet]);
    }
    run("wet_over", [t, t, 1], [M.uRes, wet, M.filled, M.gutter, next]);
    M.cur = 1 - M.cur;
    const T = part._tex;
    if (T) {          // (textures(): the maps as textures)
      run("map_textures", [t, t, 1], [M.uRes, M.filled, M.normal, next, T.normalView,
        T.surfaceView]);
    }
  }

  /** The staging buffer of the high-water mark's readback (drawnSlots). */
  _hwStage() {
    if (!this._hw) {
      this._hw = this.device.createBuffer({ size: 16,
        usage: GPUBufferUsage.MAP_READ | GPUBufferUsage.COPY_DST });
    }
    return this._hw;
  }

  /** The slots a renderer of :meth:`textures`' drops draws: the pool's slots in use up to its
   * high-water mark. Without trails the host knows it (bound); with them the trail droplets
   * are laid on the GPU, so it is the GPU's mark as each paint reads it back (a frame or two
   * late) and 256 slots more, at most the capacity. */
  get drawnSlots() {
    if (!(this.surface.trail_subdivision > 0) || this._hwSeen === undefined) return this.bound;
    return Math.min(this.capacity, this.bound, this._hwSeen + 256);
  }

  /** Each texel of body ``part``'s maps whose centre lies in one of its uv triangles, with
   * its place there (object space, m): {index: Int32Array, position: Float64Array (3 a
   * texel)}, made once from the corners table (for the wipers' bands; the texels half a texel
   * beyond an island's edge, which the bake also counts as on it, are left out). */
  _texelPlaces(part) {
    if (part._places) return part._places;
    const R = part.body.info.resolution, c = part._corners, F = part.faces;
    const index = [], position = [], taken = new Uint8Array(R * R);
    for (let f = 0; f < F; f++) {
      const o = 24 * f;
      const u = [c[o + 3], c[o + 11], c[o + 19]], v = [c[o + 4], c[o + 12], c[o + 20]];
      const den = (v[1] - v[2]) * (u[0] - u[2]) + (u[2] - u[1]) * (v[0] - v[2]);
      if (!(Math.abs(den) > 0)) continue;
      const x0 = Math.max(0, Math.floor(Math.min(...u) * R - 0.5));
      const x1 = Math.min(R - 1, Math.ceil(Math.max(...u) * R - 0.5));
      const y0 = Math.max(0, Math.floor(Math.min(...v) * R - 0.5));
      const y1 = Math.min(R - 1, Math.ceil(Math.max(...v) * R - 0.5));
      for (let y = y0; y <= y1; y++) {
        const tv = (y + 0.5) / R;
        for (let x = x0; x <= x1; x++) {
          const k = y * R + x;
          if (taken[k]) continue;
          const tu = (x + 0.5) / R;
          const a = ((v[1] - v[2]) * (tu - u[2]) + (u[2] - u[1]) * (tv - v[2])) / den;
          const b = ((v[2] - v[0]) * (tu - u[2]) + (u[0] - u[2]) * (tv - v[2])) / den;
          const g = 1 - a - b;
          if (a < -1e-9 || b < -1e-9 || g < -1e-9) continue;
          taken[k] = 1;
          index.push(k);
          for (let j = 0; j < 3; j++) position.push(a * c[o + j] + b * c[o + 8 + j] + g * c[o + 16 + j]);
        }
      }
    }
    part._places = { index: Int32Array.from(index), position: Float64Array.from(position) };
    return part._places;
  }

  /** A wiper's band over its body's maps (maps/wipe.py's TexelWipe): the texels between the
   * blade's inner and outer radius from the pivot across its axis, each with its angle
   * about the pivot from the rest direction and its streak's wetness; GPU buffers, made
   * once a wiper. */
  _wipeBand(wp) {
    if (wp.band) return wp.band;
    const { w, axis, e1, e2 } = wp, P = this._texelPlaces(wp.part);
    const lo = w.arm - 0.5 * w.blade, hi = w.arm + 0.5 * w.blade;
    const texel = [], psi = [], residual = [];
    for (let i = 0; i < P.index.length; i++) {
      const r = [0, 1, 2].map((j) => P.position[3 * i + j] - w.pivot[j]);
      const along = dot3(r, axis), ra = r.map((x, j) => x - along * axis[j]);
      const rho = Math.hypot(...ra);
      if (!(rho >= lo && rho <= hi)) continue;
      texel.push(P.index[i]);
      psi.push(Math.atan2(dot3(ra, e2), dot3(ra, e1)));
      residual.push(w.streaks * STREAK_LEVELS[Math.trunc((rho - lo) / STREAK_PITCH)]);
    }
    const n = texel.length;
    wp.band = { n, texel: this._filled(Int32Array.from(n ? texel : [0])),
      psi: this._filled(Float32Array.from(n ? psi : [0])),
      residual: this._filled(Float32Array.from(n ? residual : [0])), u: this._uniform(16) };
    return wp.band;
  }

  /** [band, uniform] of each wiper on body ``part`` whose blade moved between paints at t0
   * and t1: its swept angles, [lo, hi], from the angle every 2 ms (maps/wipe.py's
   * TexelWipe.apply). */
  _wetWipes(part, t0, t1) {
    const out = [];
    for (const wp of this.wipers) {
      if (wp.part !== part) continue;
      const k = Math.max(2, Math.ceil((t1 - t0) / 2e-3) + 1);
      let lo = Infinity, hi = -Infinity;
      for (let j = 0; j < k; j++) {
        const phi = wiperAngle(wp.w, t0 + ((t1 - t0) * j) / (k - 1));
        lo = Math.min(lo, phi);
        hi = Math.max(hi, phi);
      }
      if (!(hi > lo)) continue;
      const band = this._wipeBand(wp);
      if (!band.n) continue;
      this.device.queue.writeBuffer(band.u, 0, packWords([band.n], [null, lo, hi, 0.5 * (lo + hi)]));
      out.push([band, band.u]);
    }
    return out;
  }

  /** Body ``part``'s liquid bridges' buffers for the maps' parameters now (null: no bridge),
   * made again when bridge_radius changes. */
  _bridgeSetup(part) {
    const mp = this.maps, M = part._maps;
    if (!mp.bridge || !(mp.bridge_radius > 0)) return null;
    const key = `${mp.bridge_radius}/${mp.levels_black}/${mp.levels_gamma}/${mp.levels_white}`;
    if (part._br && part._br.key === key) return part._br;
    const R = M.R, two = 2 * R * R * 4;
    const storage = (bytes) => this._storage(bytes), filled = (data) => this._filled(data);
    const uni = (ints, floats = []) => this._uniform(16, packWords(ints, floats));
    if (part._br) for (const b of part._br.owned) b.destroy();
    const [w, r] = gaussWeights(mp.bridge_radius);
    const island = new Int32Array(part.body.tables.map_texel.buffer,
      part.body.tables.map_texel.byteOffset, R * R);
    const discs = closingParts(Math.floor(r / 2)).map((rc) => {
      const plan = DISC_PLANS[rc];
      return { steps: [0, 1].map((erode) => {
        let first = 1;
        return plan.flatMap(([d, rows]) => {
          const out = d ? [{ u: uni([R, d, erode, 0]) }] : [];
          if (rows.length) {
            out.push({ u: uni([R, erode, first, rows.length]), dys: filled(Int32Array.from(rows)) });
            first = 0;
          }
          return out;
        });
      }) };
    });
    const br = {
      key, w: filled(w), g: storage(two), tmp: storage(two), blurred: storage(two),
      spare: [storage(two), storage(two)], wide: [storage(two), storage(two)], out: storage(two),
      on: filled(Int32Array.from(island, (x) => (x >= 0 ? 1 : 0))),
      uBlur: [0, 1].map((axis) => uni([R, r, axis, 0])), discs,
      uMix: uni([R], [null, mp.levels_black, 1 / mp.levels_gamma, mp.levels_white]),
    };
    br.owned = [br.w, br.g, br.tmp, br.blurred, ...br.spare, ...br.wide, br.out, br.on,
      ...br.uBlur, br.uMix,
      ...discs.flatMap((c) => c.steps.flat().flatMap((st) => (st.dys ? [st.u, st.dys] : [st.u])))];
    part._br = br;
    return br;
  }

  /** The maps of body ``body`` (its index or name; default the first) and the droplets of
   * every body as GPU textures on this simulation's device, for a renderer on it (three.js:
   * ``new WebGPURenderer({device: sim.device})``, then ``new ExternalTexture(textures.normal)``;
   * dropsim-web/three does this for you). Made on the first call; every :meth:`paint` fills
   * them (map_textures.wgsl, drop_texture.wgsl):
   *   normal: R x R rgba8unorm, the body's tangent-space normal map (0.5 n + 0.5; x along u,
   *     y along v, z out of the surface), linear (not sRGB);
   *   surface: R x R rgba16float, its coverage, height (mm), wetness, 1;
   *   drops: width x height rgba32float (the same texture for every body), texel (i % width,
   *     floor(i / width)) is slot i's world position (m) and w: in the air its sphere's
   *     radius (m), on a surface minus its cap's contact radius (m), 0 for a free slot;
   *   normals: width x height rgba16float (the same for every body), texel i the world normal
   *     of a surface droplet's face (w 1; zero for the others);
   * with resolution R, width and height. Row y of a map is v = (y + 0.5) / R (readMaps'
   * rows); the textures stay this simulation's: do not destroy them. */
  textures(body = 0) {
    const part = this.part(body, "textures body");
    if (part._tex) return part._tex.out;
    const M = this._mapsSetup(part), d = this.device, U = GPUTextureUsage;
    const make = (w, h, format, label) => d.createTexture({ size: [w, h], format, label,
      usage: U.STORAGE_BINDING | U.TEXTURE_BINDING | U.COPY_SRC });
    if (!this._tex) {
      const width = Math.min(this.capacity, 1024), height = Math.ceil(this.capacity / width);
      const drops = make(width, height, "rgba32float", "dropsim droplets");
      const normals = make(width, height, "rgba16float", "dropsim droplets' normals");
      this._tex = { width, height, drops, normals, dropsView: drops.createView(),
        normalsView: normals.createView(), uDrops: this._uniform(16),
        frames: this._storage(16 * 4 * this.parts.length) };
    }
    const T = this._tex;
    const normal = make(M.R, M.R, "rgba8unorm", `dropsim normal map (${part.name})`);
    const surface = make(M.R, M.R, "rgba16float", `dropsim coverage, height, wetness (${part.name})`);
    part._tex = { normalView: normal.createView(), surfaceView: surface.createView(),
      out: Object.freeze({ normal, surface, drops: T.drops, normals: T.normals, resolution: M.R,
        width: T.width, height: T.height, body: part.index }) };
    return part._tex.out;
  }

  /** The GPU buffers of the maps :meth:`paint` draws for body ``body`` (its index or name;
   * default the first), for a renderer on the same device: "maps" (coverage, then height in
   * metres, R x R float32 each, gutters filled), "normal" (R x R x 3 float32 tangent-space
   * normals), "wetness" (R x R float32; another buffer after the next paint) and
   * "resolution" R. */
  mapBuffersOf(body = 0) {
    const M = this._mapsSetup(this.part(body, "mapBuffersOf body"));
    return { maps: M.filled, normal: M.normal, wetness: M.wet[M.cur], resolution: M.R };
  }

  /** The first body's map buffers (:meth:`mapBuffersOf`). */
  get mapBuffers() {
    return this.mapBuffersOf(0);
  }

  /** :meth:`paint`, then body ``body``'s maps (its index or name; default the first) read
   * back: {resolution, coverage, height (m), normal, wetness} (Float32Arrays, row 0 first, as
   * the Python engines' arrays). */
  async readMaps(body = 0) {
    const part = this.part(body, "readMaps body");
    this.paint();
    const M = part._maps, n = M.R * M.R;
    const ch = new Float32Array(await this._read(M.filled, 2 * n * 4));
    const N = new Float32Array(await this._read(M.normal, 3 * n * 4));
    const W = new Float32Array(await this._read(M.wet[M.cur], n * 4));
    return { resolution: M.R, coverage: ch.slice(0, n), height: ch.slice(n), normal: N,
      wetness: W };
  }

  /** The pool's slots up to the highest used (``n`` of them), as arrays: phase (0 free,
   * 1 surface, 2 air), face, flags, uv, velocity, position (surface droplets: object space;
   * air: world), mass, age, id (-1: free; trail droplets from 2^30 on). Drops added since the last step are not in it yet. */
  async readDroplets() {
    // (the slots up to the GPU's high-water mark: with trails the steps run over every slot)
    const top = new Uint32Array(await this._read(this.buffers.counters, 8))[1];
    const n = Math.min(this.bound, top);
    const raw = await this._read(this.buffers.slots, n * SLOT_WORDS * 4);
    const f = new Float32Array(raw), i = new Int32Array(raw);
    const pick = (w, k) => Array.from({ length: n }, (_, s) => (k === 1 ? f[s * SLOT_WORDS + w] :
      Array.from({ length: k }, (_, j) => f[s * SLOT_WORDS + w + j])));
    const ints = (w) => Array.from({ length: n }, (_, s) => i[s * SLOT_WORDS + w]);
    return { n, phase: ints(0), face: ints(1), flags: ints(2), uv: pick(4, 2), velocity: pick(6, 3),
      position: pick(12, 3), mass: pick(15, 1), age: pick(16, 1), id: ints(22) };
  }

  /** The mass budget (kg): on the surface, in the air, evaporated, film, lost (below the kill
   * plane or out of bounds), refused (the pool was full), pending (not yet in the pool);
   * "total" is their sum and "added" what was put in (equal to float32 round-off); and the
   * counts of landings, detachments, merges, losses and refusals, and of the droplets on the
   * surface and in the air (surface_count, air_count). */
  async massBudget() {
    const d = await this.readDroplets();
    const n = d.n;
    const ledger = new Float32Array(await this._read(this.buffers.ledger, n * LEDGER_WORDS * 4));
    const cnt = new Uint32Array(await this._read(this.buffers.counters, 32));
    const out = { surface: 0, air: 0, evaporated: 0, film: 0, lost: 0, refused: 0, pending: 0,
      added: this.added, landed: 0, detached: 0, merged: cnt[5], trail_drops: cnt[6],
      trail_overflow: cnt[7], refused_count: cnt[2], free_slots: cnt[0], surface_count: 0,
      air_count: 0,
      high_water: cnt[1] };
    for (let s = 0; s < n; s++) {
      if (d.phase[s] === PHASE.SURFACE) {
        out.surface += d.mass[s];
        out.surface_count += 1;
      } else if (d.phase[s] === PHASE.AIR) {
        out.air += d.mass[s];
        out.air_count += 1;
      }
      const l = LEDGER_WORDS * s;
      out.evaporated += ledger[l];
      out.film += ledger[l + 1];
      out.detached += ledger[l + 2];
      out.lost += ledger[l + 3];
      out.landed += ledger[l + 4];
    }
    out.refused = (cnt[3] + cnt[4] * 4294967296) * 1e-12;
    for (const s of this.pending) out.pending += s[15];
    out.total = out.surface + out.air + out.evaporated + out.film + out.lost + out.refused + out.pending;
    return out;
  }
}

/** A wiper's angle from rest (rad) at time t (wipers.py's wiper_angle): still before its
 * start, then each period a sweep out and back (1 - cos), then its pause. */
function wiperAngle(w, t) {
  if (t < w.start) return 0;
  const tau = (t - w.start) % (w.period + w.pause);
  const phase = Math.min(tau / w.period, 1);
  return (w.sweep * Math.PI / 180) * 0.5 * (1 - Math.cos(2 * Math.PI * phase));
}

/** An ArrayBuffer of 32-bit words, as many as the longer list (a uniform's mixed words):
 * floats[k] as a float32 where not null, else ints[k] as an int32 where not null, else 0. */
function packWords(ints, floats = []) {
  const a = new ArrayBuffer(4 * Math.max(ints.length, floats.length));
  const i = new Int32Array(a), f = new Float32Array(a);
  ints.forEach((x, k) => { if (x !== null) i[k] = x; });
  floats.forEach((x, k) => { if (x !== null) f[k] = x; });
  return a;
}

const f32 = new Float32Array(1), i32 = new Int32Array(f32.buffer);

/** The float32 next to ``x`` (its float32 rounding) towards ``dir`` (-1 or 1): numpy's
 * nextafter(float32(x), -inf or inf), as flat_bvh widens its boxes. */
function nextFloat32(x, dir) {
  f32[0] = x;
  if (f32[0] === 0) {
    i32[0] = 1;
    return dir > 0 ? f32[0] : -f32[0];
  }
  i32[0] += (f32[0] > 0) === (dir > 0) ? 1 : -1;
  return f32[0];
}

/** maps/bridge.py's gauss_weights: the blur's normalised Gaussian taps (float32) and reach
 * r = ceil(3 sigma). */
function gaussWeights(sigma) {
  const r = Math.max(Math.ceil(3 * sigma), 0);
  if (r === 0) return [new Float32Array([1]), 0];
  const w = Array.from({ length: 2 * r + 1 }, (_, k) => Math.exp(-0.5 * ((k - r) / sigma) ** 2));
  const sum = w.reduce((a, b) => a + b, 0);
  return [Float32Array.from(w, (x) => x / sum), r];
}

/** maps/bridge.py's closing_parts: disc radii of at most MAX_PASS_RADIUS adding up to rc. */
function closingParts(rc) {
  if (rc <= 0) return [];
  const n = Math.ceil(rc / MAX_PASS_RADIUS);
  return Array.from({ length: n }, (_, k) => Math.floor(rc / n) + (k < rc % n ? 1 : 0));
}

function airSlot(x, v, m) {
  const s = new Float32Array(SLOT_WORDS);
  new Int32Array(s.buffer)[0] = PHASE.AIR;
  new Int32Array(s.buffer)[1] = -1;
  s.set(v, 6);
  s.set(x, 12);
  s[15] = m;
  return s;
}

/** Make a simulation of ``body`` (from :func:`loadBody`), or of a list of bodies, on a
 * WebGPU ``device`` (asked for when not given). Options: capacity (slots), dt (s, the fixed
 * step), maxStepsPerFrame, seed, the scene file's tables water, material, surface,
 * environment and a list of rain tables, and the body's rotate (deg), translate (m),
 * angular_velocity (rad/s), tilt ([x, z] deg), velocity (m/s) or keyframes; with several
 * bodies, ``bodies``: a list (one entry a body, in order) of those placement, motion and
 * material keys for each (the ones at the top are every body's defaults; an entry's
 * material is merged over the top one); wgsl: the URL of the WGSL folder (default: ../wgsl/
 * beside this file). */
export async function createSimulation(body, opts = {}) {
  const known = ["device", "capacity", "dt", "maxStepsPerFrame", "seed", "water", "material",
    "surface", "environment", "rain", "maps", "rotate", "translate", "angular_velocity", "tilt",
    "velocity", "keyframes", "wgsl", "bodies"];
  if (opts === null || typeof opts !== "object" || Array.isArray(opts)) {
    throw new DropsimError(`createSimulation: options must be a table of values, not ${short(opts)}`);
  }
  for (const key of Object.keys(opts)) {
    if (!known.includes(key)) throw new DropsimError(unknownKey("createSimulation", key, known));
  }
  const o = { capacity: 65536, dt: 1 / 60, maxStepsPerFrame: 8, seed: 0, water: {}, material: {},
    surface: {}, environment: {}, rain: [], maps: {}, rotate: [0, 0, 0], translate: [0, 0, 0],
    angular_velocity: [0, 0, 0], tilt: [0, 0], ...opts };
  if (!Number.isInteger(o.capacity) || o.capacity < 1 || o.capacity > (1 << 22)) {
    throw new DropsimError(`capacity=${short(o.capacity)}: must be a whole number in [1, 4194304]`);
  }
  checkDt(o.dt);
  if (!Number.isInteger(o.maxStepsPerFrame) || o.maxStepsPerFrame < 1) {
    throw new DropsimError(`maxStepsPerFrame=${short(o.maxStepsPerFrame)}: must be a whole number >= 1`);
  }
  if (!Number.isInteger(o.seed) || o.seed < 0) throw new DropsimError(`seed=${short(o.seed)}: must be a whole number >= 0`);
  if (!Array.isArray(o.rain)) o.rain = [o.rain];
  const bodies = Array.isArray(body) ? body : [body];
  if (!bodies.length) throw new DropsimError("createSimulation: give at least one body");
  bodies.forEach((b, k) => {
    if (!b || !b.tables || !b.tables.bvh_nodes) {
      const which = Array.isArray(body) ? `body ${k}` : "a body";
      throw new DropsimError(`createSimulation: give ${which} from loadBody(URL of NAME.web.glb); ` +
        "a file without its BVH tables is from an older dropsim: write it again with `dropsim export-web`");
    }
  });
  // each body's placement, motion and material: the top's, then its entry's
  const top = Object.fromEntries(BODY_KEYS.filter((k) => k in o).map((k) => [k, o[k]]));
  let entries = bodies.map(() => ({}));
  if (o.bodies !== undefined) {
    if (!Array.isArray(o.bodies) || o.bodies.length !== bodies.length) {
      throw new DropsimError(`createSimulation: bodies=${short(o.bodies)}: give a list of ` +
        `${bodies.length} table${bodies.length > 1 ? "s" : ""} (one a body, in order) of ` +
        BODY_KEYS.join(", "));
    }
    entries = o.bodies.map((e, k) => {
      if (e === null || typeof e !== "object" || Array.isArray(e)) {
        throw new DropsimError(`createSimulation: bodies[${k}]: must be a table of ${BODY_KEYS.join(", ")}`);
      }
      for (const key of Object.keys(e)) {
        if (!BODY_KEYS.includes(key)) throw new DropsimError(unknownKey(`bodies[${k}]`, key, BODY_KEYS));
      }
      return e;
    });
  }
  o.bodies = entries.map((e) => {
    const b = { ...top, ...e, material: { ...top.material, ...(e.material || {}) } };
    // (an entry's keyframes or velocity take the place of the top's spin or motion)
    if (e.keyframes !== undefined && e.angular_velocity === undefined) b.angular_velocity = [0, 0, 0];
    if (e.keyframes !== undefined && e.velocity === undefined) delete b.velocity;
    if ((e.velocity !== undefined || e.angular_velocity !== undefined) && e.keyframes === undefined) delete b.keyframes;
    return b;
  });
  o.bodies.forEach((b) => checkMotion(b));   // (before the programs are compiled: quick)
  const device = o.device || await sharedDevice();
  const base = o.wgsl ? new URL(o.wgsl, typeof location !== "undefined" ? location.href : undefined)
    : new URL("../wgsl/", import.meta.url);
  return new Simulation(device, bodies, await compiledPrograms(device, base), o);
}

/** The device the simulations made without one share (made at the first; made again after
 * it is lost or destroyed): one device, so one set of compiled programs. */
let shared = null;
async function sharedDevice() {
  if (shared && !shared.gone) return shared.device;
  if (typeof navigator === "undefined" || !navigator.gpu) {
    throw new DropsimError("this browser has no WebGPU (navigator.gpu): use a current Chrome, " +
      "Edge or Safari, or `dropsim view` (the server mode) on this machine");
  }
  const adapter = await navigator.gpu.requestAdapter({ powerPreference: "high-performance" });
  if (!adapter) throw new DropsimError("WebGPU gave no adapter on this machine");
  const device = await adapter.requestDevice({ requiredLimits: {
    maxStorageBuffersPerShaderStage: Math.min(adapter.limits.maxStorageBuffersPerShaderStage, 10) } });
  const s = { device, gone: false };
  device.lost.then(() => { s.gone = true; });
  const destroy = device.destroy.bind(device);   // (known at once, before lost resolves)
  device.destroy = () => { s.gone = true; destroy(); };
  shared = s;
  return device;
}

/** The WGSL programs compiled on ``device`` from the folder ``base`` (compiled once a device
 * and folder: about 1.5 s on a CPU adapter, shared by every simulation on it). */
const compiled = new WeakMap();
function compiledPrograms(device, base) {
  let byBase = compiled.get(device);
  if (!byBase) compiled.set(device, (byBase = new Map()));
  const key = String(base);
  if (!byBase.has(key)) {
    const made = (async () => {
      const programs = {};
      for (const name of PROGRAMS) {
        const code = await wgslSource(base, name);
        const module = device.createShaderModule({ code, label: name });
        const info = await module.getCompilationInfo();
        const errs = info.messages.filter((m) => m.type === "error");
        if (errs.length) throw new DropsimError(`${name}.wgsl: ${errs.map((m) => `${m.lineNum}: ${m.message}`).join("; ")}`);
        programs[name] = await device.createComputePipelineAsync({ layout: "auto",
          compute: { module, entryPoint: "main" }, label: name });
      }
      return Object.freeze(programs);
    })();
    byBase.set(key, made);
    made.catch(() => byBase.delete(key));      // (a failed compile is tried again next time)
  }
  return byBase.get(key);
}

/** The WGSL programs the page runs (files of ../wgsl/). */
export const PROGRAMS = Object.freeze(["emit", "emit_commit", "air_gather", "air", "air_events",
  "surface", "surface_events", "pack_drops", "clear", "splat", "gutter_fill", "normals",
  "wipe", "wipe_events", "coalesce_points", "coalesce_setup", "grid_count", "scan_block",
  "scan_add", "grid_scatter", "grid_rank", "coalesce_fast", "coalesce_partners",
  "coalesce_fast_partners", "coalesce_claim", "coalesce_merge", "coalesce_free", "trail_gather",
  "count_uniform", "trails", "trail_lay", "blur", "morph_widen", "morph_rows", "bridge_mix",
  "wet_age", "strokes", "wet_over", "map_textures", "drop_texture", "wipe_wet", "deform_faces",
  "deform_normals", "deform_tensor", "deform_average", "deform_shape", "deform_hinge"]);

/** (joinTables, for the tests) */
export { joinTables as _joinTables };
