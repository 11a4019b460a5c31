// Types of dropsim-web/three (./three.js): the page's droplets in three.js's WebGPURenderer.
import type { BufferGeometry, ExternalTexture, Mesh, MeshStandardNodeMaterial, NodeMaterial } from "three/webgpu";
import type { Body, Simulation } from "./dropsim.js";

/** The body's mesh as a BufferGeometry (position, normal, the atlas's uv, index). */
export declare function bodyGeometry(body: Body): BufferGeometry;

/** Simulation.textures(body) as three.js textures (one set a body; drops and normals shared). */
export declare function dropletTextures(sim: Simulation, body?: number | string): Readonly<{
  normal: ExternalTexture; surface: ExternalTexture; drops: ExternalTexture;
  normals: ExternalTexture; resolution: number; width: number; height: number; body: number }>;

export interface WetMaterialOptions {
  color?: number | string;      // the dry colour (default 0xb8a99a)
  roughness?: number;           // dry, in [0, 1] (default 0.7)
  wetRoughness?: number;        // under a drop or wet, in [0, 1] (default 0.05)
  darkening?: number;           // the fraction of the colour a soaked surface loses (0.35)
  normalScale?: number;         // the droplets' normal map's strength (1)
  metalness?: number;           // (0)
  body?: number | string;       // the body whose maps it wears (default the first)
}

/** A MeshStandardNodeMaterial with the droplets' normal map, roughness and colour. */
export declare function wetMaterial(sim: Simulation, opts?: WetMaterialOptions): MeshStandardNodeMaterial;

/** The droplets in the air as one instanced mesh placed on the GPU (world positions). */
export declare function airDrops(sim: Simulation, opts?: { material?: NodeMaterial; detail?: number }): Mesh;

/** The droplets on the surface as one instanced mesh of domes (their caps' contact radius,
 * `flatten` times as tall along y), placed on the GPU. */
export declare function surfaceDrops(sim: Simulation,
  opts?: { material?: NodeMaterial; detail?: number; flatten?: number;
           geometry?: BufferGeometry }): Mesh;
