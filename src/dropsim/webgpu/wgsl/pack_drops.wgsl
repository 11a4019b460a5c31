// Before splat.wgsl, for a pool that stays on the GPU (the browser package): each slot as the
// splat reads it (8 words: phase, face, id, u, v, mass, and its velocity in its face's uv,
// J^+ v), as webgpu/splat.py's pack_drops makes it on the host. One invocation a slot.
//
//   slots: 24 a slot (surface.wgsl's layout), read; faces: surface.wgsl's (J^+ at 19..24,
//   row-major 2 x 3), read; drops: 8 a slot, written

struct P { n: u32, _a: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read_write> drops: array<f32>;
@group(0) @binding(3) var<storage, read> faces: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    let d = 8u * i;
    drops[d] = slots[s];
    drops[d + 1u] = slots[s + 1u];
    drops[d + 2u] = slots[s + 22u];
    drops[d + 3u] = slots[s + 4u];
    drops[d + 4u] = slots[s + 5u];
    drops[d + 5u] = slots[s + 15u];
    var w = vec2<f32>(0.0);
    if (bitcast<i32>(slots[s]) == 1) {                 // (a surface droplet: its face's J^+)
        let k = 36u * u32(bitcast<i32>(slots[s + 1u])) + 19u;
        let v = vec3<f32>(slots[s + 6u], slots[s + 7u], slots[s + 8u]);
        w = vec2<f32>(dot(vec3<f32>(faces[k], faces[k + 1u], faces[k + 2u]), v),
                      dot(vec3<f32>(faces[k + 3u], faces[k + 4u], faces[k + 5u]), v));
    }
    drops[d + 6u] = w.x;
    drops[d + 7u] = w.y;
}
