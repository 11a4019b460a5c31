// Coalescence in the page, after coalesce_merge.wgsl (which has already emptied the slot
// merged away and given its mass and momentum to the one that keeps the droplet): each slot
// merged away goes on the free stack, and the merges are counted in counters[5] (what
// webgpu/stages.py's WgpuCoalesceStep does on the Python host). Integer atomics only.
//
// Buffers: merged (1: the slot was merged away), free and counters as in lib_pool.wgsl.

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> merged: array<u32>;
@group(0) @binding(2) var<storage, read_write> free: array<u32>;
@group(0) @binding(3) var<storage, read_write> counters: array<atomic<u32>>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n || merged[i] != 1u) { return; }
    let top = atomicAdd(&counters[0], 1u);
    free[top] = i;
    atomicAdd(&counters[5], 1u);
}
