// Before air.wgsl, for a pool that stays on the GPU (the browser package): each slot's air
// state in air.wgsl's 12-word layout (x, mass, v, phase, a, age), so that the air step runs
// unchanged on the pool's slots. One invocation a slot.
//
//   slots: 24 a slot (surface.wgsl's layout), read; drops: 12 a slot, written

struct P { n: u32, _a: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read_write> drops: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    let d = 12u * i;
    for (var k = 0u; k < 3u; k++) {
        drops[d + k] = slots[s + 12u + k];          // position (world, for an air drop)
        drops[d + 4u + k] = slots[s + 6u + k];      // velocity
        drops[d + 8u + k] = slots[s + 9u + k];      // acceleration
    }
    drops[d + 3u] = slots[s + 15u];
    drops[d + 7u] = slots[s];                       // phase (its bits)
    drops[d + 11u] = slots[s + 16u];
}
