// The neighbour grid, step 3: every point written into its cell's range of `sorted`, which
// starts at starts[cell] (the exclusive prefix sum of the counts), at a place taken with an
// integer atomic; grid_rank.wgsl then puts each cell's points in index order, so the grid
// is the same whatever order the GPU ran the points in.

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> cell_of: array<i32>;
@group(0) @binding(2) var<storage, read> starts: array<u32>;
@group(0) @binding(3) var<storage, read_write> fill: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> sorted: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.y * 65535u * 64u + g.x;
    if (k >= p.n) { return; }
    let c = cell_of[k];
    if (c < 0) { return; }
    let at = starts[c] + atomicAdd(&fill[c], 1u);
    sorted[at] = k;
}
