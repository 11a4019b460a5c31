// The neighbour grid, step 1 of a counting sort: each point's cell in a periodic grid of
// dim^3 cells of edge `cell` (as Warp's HashGrid wraps its cells), and one more point in that
// cell's count (an integer atomic: exact). Points are 4 floats (x, y, z, unused); a point
// whose group (an i32 a point) is negative is left out (cell -1).

struct P { n: u32, dim: i32, cell: f32, _a: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> groups: array<i32>;
@group(0) @binding(3) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> cell_of: array<i32>;

//! include lib_grid.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = g.y * 65535u * 64u + g.x;
    if (k >= p.n) { return; }
    if (groups[k] < 0) {
        cell_of[k] = -1;
        return;
    }
    let q = floor(points[k].xyz / p.cell);
    let d = p.dim;
    let c = cell_index(i32(q.x), i32(q.y), i32(q.z), d);
    cell_of[k] = c;
    atomicAdd(&counts[c], 1u);
}
