// Trails in the page (the browser package keeps the pool on the GPU), before trails.wgsl:
// the trail requests of this step's surface step gathered into trails.wgsl's request list
// (what webgpu/stages.py's WgpuSurfaceStep hands the trail stage on the Python host): a
// droplet still on the surface (event 0) whose out asks for trail droplets. At most
// p.max_req requests a step (their places' buffer is sized for that); one more is counted
// in tally[1] and lays nothing this step. The list's order is the atomics' (trail_lay.wgsl
// does not depend on it but for which free slots each request takes).
//
// Buffers: slots (surface.wgsl's layout), outs (surface.wgsl's: event, trail count, face,
// uv (2), back (3)), reqs (trails.wgsl's 12 words a request, written), tally (atomic u32:
// 0 the requests, 1 those refused, 2 the slots taken: trail_lay.wgsl).

struct P { n: u32, max_req: u32, _a: u32, _b: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> outs: array<f32>;
@group(0) @binding(3) var<storage, read_write> reqs: array<f32>;
@group(0) @binding(4) var<storage, read_write> tally: array<atomic<u32>>;

const SURFACE: i32 = 1;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    if (bitcast<i32>(slots[24u * i]) != SURFACE || i32(outs[8u * i]) != 0) { return; }
    let c = i32(outs[8u * i + 1u]);
    if (c <= 0) { return; }
    let r = atomicAdd(&tally[0], 1u);
    if (r >= p.max_req) {
        atomicAdd(&tally[1], 1u);
        return;
    }
    let q = 12u * r;
    reqs[q] = bitcast<f32>(i32(i));
    reqs[q + 1u] = bitcast<f32>(c);
    for (var w = 2u; w < 8u; w++) { reqs[q + w] = outs[8u * i + w]; }    // face, uv, back
    reqs[q + 8u] = slots[24u * i + 15u];
    reqs[q + 9u] = 0.0;
    reqs[q + 10u] = 0.0;
    reqs[q + 11u] = 0.0;
}
