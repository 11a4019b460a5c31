// Trails in the page, after trail_lay.wgsl (one invocation): the free stack's top and the
// high-water mark after the slots the requests took (tally[2] of them, as emit_commit.wgsl
// moves them after new drops).

struct P { capacity: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(2) var<storage, read> tally: array<u32>;

@compute @workgroup_size(1, 1, 1)
fn main() {
    let k = tally[2];
    let top = atomicLoad(&counters[0]);
    let high = atomicLoad(&counters[1]);
    let from_stack = min(k, top);
    atomicStore(&counters[0], top - from_stack);
    atomicStore(&counters[1], min(high + (k - from_stack), p.capacity));
}
