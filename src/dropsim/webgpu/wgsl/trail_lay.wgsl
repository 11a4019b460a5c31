// Trails in the page, after trails.wgsl: each request's trail droplets laid where trails.wgsl
// found their places (physics/trails.py's emit_trails, webgpu/trails.py's lay): each place
// the walk reached takes a slot, the free stack's first and then those above the high-water
// mark (lib_pool.wgsl's pool), with trail_fraction of the droplet's mass, which the droplet
// loses; a request that finds the pool full stops there (counted in counters[7]). Each
// request takes a run of new-slot numbers by one atomicAdd on tally[2] (the slots are a
// function of that number: no two requests meet on a slot); emit_commit.wgsl then moves the
// stack's top and the mark. Trail droplets get ids from id_base (2^30) on, counted in
// counters[6] (the host numbers the droplets it adds below that).
//
// Buffers: reqs (trails.wgsl's), places (trails.wgsl's outs: 8 words a place, 64 places a
// request), slots (surface.wgsl's layout), free, counters (lib_pool.wgsl's), tally
// (trail_gather.wgsl's).

struct P { max_req: u32, capacity: u32, fraction: f32, id_base: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> reqs: array<f32>;
@group(0) @binding(2) var<storage, read> places: array<f32>;
@group(0) @binding(3) var<storage, read_write> slots: array<f32>;
@group(0) @binding(4) var<storage, read> free: array<u32>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> tally: array<atomic<u32>>;

const SURFACE: i32 = 1;
const TRAIL: i32 = 2;
const PLACES: u32 = 64u;      // (trails.py's MAX_TRAILS)

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let r = g.y * 65535u * 64u + g.x;
    if (r >= min(atomicLoad(&tally[0]), p.max_req)) { return; }
    let q = 12u * r;
    let i = u32(bitcast<i32>(reqs[q]));
    let k = u32(bitcast<i32>(reqs[q + 1u]));
    var arrived = 0u;
    for (var j = 0u; j < k; j++) {
        if (places[8u * (PLACES * r + j)] == 1.0) { arrived += 1u; }
    }
    if (arrived == 0u) { return; }
    var t = atomicAdd(&tally[2], arrived);
    let top = atomicLoad(&counters[0]);          // (no program moves them before the commit)
    let high = atomicLoad(&counters[1]);
    let mt = slots[24u * i + 15u] * p.fraction;
    var made = 0u;
    for (var j = 0u; j < k; j++) {
        let o = 8u * (PLACES * r + j);
        if (places[o] != 1.0) { continue; }
        var s = 0u;
        if (t < top) {
            s = free[top - 1u - t];
        } else {
            s = high + (t - top);
            if (s >= p.capacity) {
                atomicAdd(&counters[7], 1u);
                break;
            }
        }
        t += 1u;
        let w = 24u * s;
        slots[w] = bitcast<f32>(SURFACE);
        slots[w + 1u] = places[o + 1u];                       // face (its bits)
        slots[w + 2u] = bitcast<f32>(TRAIL);
        slots[w + 4u] = places[o + 2u];
        slots[w + 5u] = places[o + 3u];
        for (var c = 6u; c < 12u; c++) { slots[w + c] = 0.0; }   // velocity, acceleration
        slots[w + 12u] = places[o + 4u];
        slots[w + 13u] = places[o + 5u];
        slots[w + 14u] = places[o + 6u];
        slots[w + 15u] = mt;
        slots[w + 16u] = 0.0;                                  // age
        slots[w + 17u] = 0.0;                                  // trail_acc
        slots[w + 21u] = 0.0;
        slots[w + 22u] = bitcast<f32>(p.id_base + atomicAdd(&counters[6], 1u));
        made += 1u;
    }
    slots[24u * i + 15u] = slots[24u * i + 15u] - f32(made) * mt;
}
