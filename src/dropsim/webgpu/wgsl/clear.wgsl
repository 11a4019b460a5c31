// Zero n 32-bit words of a buffer (before a splat draws into it with atomics).

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.y * 65535u * 64u + g.x;
    if (k < p.n) { dst[k] = 0u; }
}
