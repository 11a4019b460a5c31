// The neighbour grid, step 4: each point's place among its cell's points in index order
// (the number of points of its cell with a smaller index, counted over the cell's range as
// grid_scatter.wgsl left it), so that `sorted` is the same whatever order the GPU ran the
// points in. One invocation a point, as many reads as its cell has points.

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> cell_of: array<i32>;
@group(0) @binding(2) var<storage, read> starts: array<u32>;
@group(0) @binding(3) var<storage, read> counts: array<u32>;
@group(0) @binding(4) var<storage, read> scattered: array<u32>;
@group(0) @binding(5) var<storage, read_write> sorted: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.y * 65535u * 64u + g.x;
    if (k >= p.n) { return; }
    let c = cell_of[k];
    if (c < 0) { return; }
    let s = starts[c];
    let m = counts[c];
    var rank = 0u;
    for (var a = 0u; a < m; a++) {
        if (scattered[s + a] < k) { rank++; }
    }
    sorted[s + rank] = k;
}
