// The droplets as a texture an instanced mesh reads (Simulation.textures in the browser
// package): texel (i % width, i / width) of `drops` (rgba32float) is slot i's position in the
// world (m) and
//   w > 0: a droplet in the air, the radius of its sphere (m);
//   w < 0: a droplet on the surface, minus the contact radius of its cap (m: the cap of its
//          volume at its body's contact angle), its position taken from its body's frame to
//          the world's (the frame at the paint's time);
//   w = 0: a free slot;
// and texel i of `normals` (rgba16float) the unit normal of a surface droplet's face in the
// world (w 1; 0 0 0 0 for the others), which a renderer stands its dome on.
// One invocation a slot.
//
//   slots: 24 a slot (surface.wgsl's layout: phase at 0, face at 1, position at 12..14, mass
//   at 15); faces: surface.wgsl's (the face's normal, object space, at 0..2; its body at 25);
//   frames: 16 a body: its rotation's rows (world from object) r0 (3), sin t, r1 (3),
//   pi (2 - 3 cos t + cos^3 t) / 3 (a cap's volume over its contact radius cubed), r2 (3), 0,
//   origin (3), 0 (t: the body's contact angle)

struct P { n: u32, width: u32, density: f32, _a: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var drops: texture_storage_2d<rgba32float, write>;
@group(0) @binding(3) var<storage, read> faces: array<f32>;
@group(0) @binding(4) var normals: texture_storage_2d<rgba16float, write>;
@group(0) @binding(5) var<storage, read> frames: array<vec4<f32>>;

const SURFACE: i32 = 1;
const AIR: i32 = 2;
const PI: f32 = 3.14159265358979;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    let phase = bitcast<i32>(slots[s]);
    let vol = max(slots[s + 15u], 0.0) / p.density;
    var x = vec3<f32>(slots[s + 12u], slots[s + 13u], slots[s + 14u]);
    var r = 0.0;
    var nw = vec4<f32>(0.0);
    if (phase == AIR) {
        r = pow(vol * 3.0 / (4.0 * PI), 1.0 / 3.0);
    } else if (phase == SURFACE) {
        let k = 36u * u32(bitcast<i32>(slots[s + 1u]));
        let b = 4u * u32(bitcast<i32>(faces[k + 25u]));
        let r0 = frames[b];
        let r1 = frames[b + 1u];
        let r2 = frames[b + 2u];
        r = -pow(vol / r1.w, 1.0 / 3.0) * r0.w;
        x = vec3<f32>(dot(r0.xyz, x), dot(r1.xyz, x), dot(r2.xyz, x)) + frames[b + 3u].xyz;
        let n = vec3<f32>(faces[k], faces[k + 1u], faces[k + 2u]);
        nw = vec4<f32>(normalize(vec3<f32>(dot(r0.xyz, n), dot(r1.xyz, n), dot(r2.xyz, n))),
                       1.0);
    }
    let at = vec2<i32>(i32(i % p.width), i32(i / p.width));
    textureStore(drops, at, vec4<f32>(x, r));
    textureStore(normals, at, nw);
}
