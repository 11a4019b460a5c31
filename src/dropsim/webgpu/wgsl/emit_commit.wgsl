// After emit.wgsl, or trail_lay.wgsl (p.k copied there from its tally on the GPU): the free
// stack's top and the high-water mark after p.k new drops (one invocation).
//
//   counters: lib_pool.wgsl's, read and written

struct P { k: u32, capacity: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> counters: array<atomic<u32>>;

@compute @workgroup_size(1, 1, 1)
fn main() {
    let top = atomicLoad(&counters[0]);
    let high = atomicLoad(&counters[1]);
    let from_stack = min(p.k, top);
    atomicStore(&counters[0], top - from_stack);
    atomicStore(&counters[1], min(high + (p.k - from_stack), p.capacity));
}
