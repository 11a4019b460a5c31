// Types of dropsim-web (./dropsim.js).

export declare const FORMAT: "dropsim-web-body";
export declare const PHASE: { readonly FREE: 0; readonly SURFACE: 1; readonly AIR: 2 };

export declare class DropsimError extends Error {}

/** A scene file table: "water", "material", "surface" or "environment". */
export type Table = "water" | "material" | "surface" | "environment" | "rain" | "maps";
export type Params = Record<string, number | boolean | string | number[] | null>;

export declare function makeParams(table: Table, given?: Params): Params;
export declare function repr(value: unknown): string;

export interface Body {
  name: string;
  faces: number;
  info: { format: string; version: number; resolution: number; triangles: number;
          islands: number; area: number; tables: Record<string, { bufferView: number; rows: number; words: number }> };
  tables: { corners: Float32Array; faces: Float32Array; hes: Float32Array };
  /** uv: the atlas's (v up: row 0 of a map is v = 0; a normal map needs normalScale (1, 1)) */
  mesh: { position: Float32Array; normal: Float32Array; uv: Float32Array; index: Uint16Array | Uint32Array };
}

export declare function parseGLB(buffer: ArrayBuffer): { json: any; bin: ArrayBuffer };
export declare function readBody(buffer: ArrayBuffer, name?: string): Body;
export declare function loadBody(url: string | URL): Promise<Body>;
export declare function wgslSource(base: URL, name: string): Promise<string>;

/** A body of a simulation: its index, or its file's name. */
export type BodyRef = number | string;

export interface Droplet {
  uv: [number, number]; mass: number;
  /** the body (default the first) and its own face index (default: found from uv) */
  body?: BodyRef; face?: number;
  /** m/s along the surface, in the body's frame (default at rest) */
  velocity?: [number, number, number];
}

export interface Droplets {
  n: number;
  phase: number[]; face: number[]; flags: number[]; id: number[];
  uv: [number, number][]; velocity: [number, number, number][];
  position: [number, number, number][]; mass: number[]; age: number[];
}

export interface MassBudget {
  surface: number; air: number; evaporated: number; film: number; lost: number;
  refused: number; pending: number; added: number; total: number;
  landed: number; detached: number; merged: number; trail_drops: number;
  trail_overflow: number; refused_count: number;
  free_slots: number; high_water: number; surface_count: number; air_count: number;
}

/** A body's placement, motion and material (createSimulation's top keys, or an entry of its
 * `bodies`). */
export interface BodyOptions {
  rotate?: [number, number, number];
  translate?: [number, number, number];
  angular_velocity?: [number, number, number];
  tilt?: [number, number];
  /** a body moving at this constant velocity (m/s; not with keyframes) */
  velocity?: [number, number, number] | null;
  /** a keyframed body (the scene file's keyframes; not with angular_velocity or velocity) */
  keyframes?: { time: number; translate?: [number, number, number];
    rotate?: [number, number, number] }[] | null;
  material?: Params;
}

/** The simulation's options; the body keys (BodyOptions) place the body, or with several are
 * every body's defaults. */
export interface SimulationOptions extends BodyOptions {
  device?: GPUDevice;
  capacity?: number;
  dt?: number;
  maxStepsPerFrame?: number;
  seed?: number;
  water?: Params; surface?: Params; environment?: Params; maps?: Params;
  rain?: Params[];
  wgsl?: string | URL;
  /** with several bodies: one entry a body, in order, over the top keys (every body's
   * defaults; an entry's material merged over the top one) */
  bodies?: BodyOptions[];
}

/** One body of a simulation (Simulation.parts). */
export interface Part {
  readonly body: Body; readonly index: number; readonly name: string;
  /** where its faces start in the pool's face numbers (Droplets.face) */
  readonly faceOffset: number;
  material: Params;
}

export declare class Simulation {
  readonly device: GPUDevice;
  /** the first body (a simulation of one) */
  readonly body: Body;
  /** every body, in the order given */
  readonly bodies: Body[];
  readonly parts: Part[];
  part(body?: BodyRef): Part;
  readonly capacity: number;
  n: number; time: number; steps: number; dt: number;
  water: Params; surface: Params; environment: Params;
  /** the first body's material; materialOf(k) another's */
  readonly material: Params;
  materialOf(body?: BodyRef): Params;
  /** placement, motion and "material.KEY" of `body` (default the first); the others for all */
  set(key: string, value: unknown, body?: BodyRef): void;
  rotation(t?: number, body?: BodyRef): number[];
  /** a body's frame at t (world from object, row-major R; origin in m) */
  frame(t?: number, body?: BodyRef): { R: number[]; origin: [number, number, number] };
  /** a body's motion at t over a step dt: central differences, world axes */
  motion(t: number, dt: number, body?: BodyRef): { R: number[]; origin: number[]; velocity: number[];
    acceleration: number[]; omega: number[]; alpha: number[] };
  /** whether any body moves */
  readonly moving: boolean;
  /** the first body's placement */
  readonly tilt: [number, number]; readonly rotate: number[]; readonly translate: number[];
  /** a body's own face index of a uv, or -1 */
  locate(uv: [number, number], body?: BodyRef): number;
  addDroplets(drops: Droplet[]): number[];   // ids; in the pool after flush() or a step
  /** a wiper: the scene file's [[wipers]] keys (body, pivot, rest, axis, arm, blade, sweep,
   * period, pause, start, film); returns its index */
  addWiper(wiper: { [key: string]: number | number[] | string | null }): number;
  /** the wipers' blades at t (default now), each in its body's frame */
  wiperBlades(t?: number): { inner: number[]; outer: number[]; axis: number[]; angle: number;
    body: number }[];
  /** a heated zone: R rows of R values in [0, 1] (row 0 at v = 0), kg/(m s) at 1; null: none */
  setHeat(image: number[][] | null, rate?: number, body?: BodyRef): void;
  /** a flow texture: R rows of R [x, y, z], the air per unit free-stream speed; null: none */
  setFlow(flow: [number, number, number][][] | null, body?: BodyRef): void;
  /** a deforming body: fn(t) gives its file's vertices at t (3 numbers each, object space, in
   * the order of body.mesh.position); null: rigid again, at rest */
  setDeformation(fn: ((t: number) => ArrayLike<number>) | null, body?: BodyRef): void;
  step(dt?: number): void;
  /** Fixed steps for `seconds` of wall time (at most maxStepsPerFrame); 0 while the GPU is
   * still on the last call's steps. Returns the steps run. */
  advance(seconds: number): number;
  readDroplets(): Promise<Droplets>;
  paint(): void;
  /** A body's maps and every body's droplets as GPU textures on `device`, filled by every
   * paint() (drops and normals: the same textures for each body). */
  textures(body?: BodyRef): Readonly<{ normal: GPUTexture; surface: GPUTexture; drops: GPUTexture;
    normals: GPUTexture;
    resolution: number; width: number; height: number; body: number }>;
  /** the slots a renderer of textures().drops draws (the pool's high-water mark) */
  readonly drawnSlots: number;
  readonly mapBuffers: { maps: GPUBuffer; normal: GPUBuffer; wetness: GPUBuffer; resolution: number };
  mapBuffersOf(body?: BodyRef): { maps: GPUBuffer; normal: GPUBuffer; wetness: GPUBuffer; resolution: number };
  readMaps(body?: BodyRef): Promise<{ resolution: number; coverage: Float32Array; height: Float32Array;
    normal: Float32Array; wetness: Float32Array }>;
  flush(): void;
  addAirDroplets(drops: { position: [number, number, number]; velocity?: [number, number, number]; mass: number }[]): number[];
  addRain(rain?: Params): { numberFlux: number; waterFlux: number; emitted: number; emittedMass: number };
  clearRain(): void;
  /** a source (the scene file's type = "source" keys: uv or point, mass_rate, droplet_mass,
   * start, stop) */
  addSource(source: Params): { emitted: number; emittedMass: number };
  /** air drops released once (type = "drops": positions, velocity, mass, time) */
  addDrops(drops: Params): { emitted: number; emittedMass: number };
  /** condensation at the next step (type = "condensation": count, median_diameter, sigma) */
  addCondensation(condensation: Params): { emitted: number; emittedMass: number };
  /** sweat (type = "sweat": point, radius, pores, mass_rate, droplet_mass, start, stop) */
  addSweat(sweat: Params): { emitted: number; emittedMass: number };
  /** any of the above by the scene file's [[emitters]] table and its type */
  addEmitter(emitter: Params & { type: "rain" | "source" | "drops" | "condensation" | "sweat" }): unknown;
  heightRange(): [number, number];
  killHeight(): number;
  massBudget(): Promise<MassBudget>;
}

export declare const PROGRAMS: readonly string[];

/** Without options.device the simulations share one device (a new one once it is destroyed
 * or lost); the programs are compiled once a device. */
export declare function createSimulation(body: Body | Body[], options?: SimulationOptions): Promise<Simulation>;
