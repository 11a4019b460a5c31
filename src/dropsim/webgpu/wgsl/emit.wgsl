// New droplets into a pool that stays on the GPU (the browser package): new drop k (24 words,
// surface.wgsl's slot layout, made by the host) goes to the slot on top of the free stack less
// k, or, once the stack is used up, to the next slot above the high-water mark; one that
// finds the pool full is counted (lib_pool.wgsl's counters 2-4) and dropped. emit_commit.wgsl
// then moves the stack's top and the mark. The places are a function of k alone (no race).
//
//   incoming: 24 words a new drop, read; slots: written; free: read; counters: read here

struct P { k: u32, capacity: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> incoming: array<f32>;
@group(0) @binding(2) var<storage, read_write> slots: array<f32>;
@group(0) @binding(3) var<storage, read_write> free: array<u32>;
@group(0) @binding(4) var<storage, read_write> counters: array<atomic<u32>>;

const PG_PER_KG: f32 = 1e12;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.y * 65535u * 64u + g.x;
    if (k >= p.k) { return; }
    let top = atomicLoad(&counters[0]);
    let high = atomicLoad(&counters[1]);
    var slot = 0u;
    if (k < top) {
        slot = free[top - 1u - k];
    } else {
        slot = high + (k - top);
        if (slot >= p.capacity) {
            atomicAdd(&counters[2], 1u);
            let pg = u32(round(incoming[24u * k + 15u] * PG_PER_KG));
            let old = atomicAdd(&counters[3], pg);
            if (old + pg < old) { atomicAdd(&counters[4], 1u); }      // carry
            return;
        }
    }
    for (var w = 0u; w < 24u; w++) {
        slots[24u * slot + w] = incoming[24u * k + w];
    }
}
