// The page's maps as textures a renderer samples (Simulation.textures in the browser
// package), after paint(): from the maps' buffers, each texel of
//   normal_tex (rgba8unorm): the tangent-space normal n as 0.5 n + 0.5, alpha 1 (a normal
//     map as three.js and glTF read it: x along u, y along v, z out of the surface);
//   surface_tex (rgba16float): coverage, height in millimetres, wetness, 1.
// Row y of a texture is row y of the buffers (v = (y + 0.5) / R, as readMaps gives them).
// One invocation a texel.
//
//   maps: coverage, then height (m), R x R each (gutters filled); normal: R x R x 3;
//   wet: R x R (the wetness buffer paint() wrote last)

struct P { res: i32, _a: i32, _b: i32, _c: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> maps: array<f32>;
@group(0) @binding(2) var<storage, read> normal: array<f32>;
@group(0) @binding(3) var<storage, read> wet: array<f32>;
@group(0) @binding(4) var normal_tex: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(5) var surface_tex: texture_storage_2d<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let R = p.res;
    if (i32(g.x) >= R || i32(g.y) >= R) { return; }
    let i = i32(g.y) * R + i32(g.x);
    let at = vec2<i32>(i32(g.x), i32(g.y));
    let n = vec3<f32>(normal[3 * i], normal[3 * i + 1], normal[3 * i + 2]);
    textureStore(normal_tex, at, vec4<f32>(clamp(0.5 * n + vec3<f32>(0.5), vec3<f32>(0.0),
                                                  vec3<f32>(1.0)), 1.0));
    textureStore(surface_tex, at, vec4<f32>(maps[i], 1000.0 * maps[R * R + i], wet[i], 1.0));
}
