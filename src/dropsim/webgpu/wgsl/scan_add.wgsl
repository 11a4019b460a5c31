// Exclusive prefix sum, second step: every element of block k (512 a block) gets the
// exclusive scan of the blocks' totals, sums[k], added (see scan_block.wgsl).

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read> sums: array<u32>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(local_invocation_id) l: vec3<u32>, @builtin(workgroup_id) w: vec3<u32>) {
    let base = w.x * 512u;
    let add = sums[w.x];
    for (var k = l.x; k < 512u; k += 256u) {
        if (base + k < p.n) { data[base + k] += add; }
    }
}
