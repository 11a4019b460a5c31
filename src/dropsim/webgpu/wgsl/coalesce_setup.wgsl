// Coalescence in the page (the browser package keeps the pool on the GPU, so nothing is read
// back between the programs): the cells of the two grids, computed as webgpu/coalesce.py's
// Coalesce.run computes them on the host, written into four uniforms that the host then
// copies into their buffers: the neighbour grid's cell, twice the largest contact radius
// that coalesce_points.wgsl found (at least 2e-7 m), for grid_count.wgsl (words 0-3: n, dim,
// cell, 0) and coalesce_partners.wgsl (words 4-15, its P with cell and a_max); the fast
// drops' grid's cell, 1.02 times the widest box coalesce_fast.wgsl found plus 1e-9 m
// (coalesce.py's fast_cell), for grid_count.wgsl (words 16-19) and
// coalesce_fast_partners.wgsl (words 20-27). `given` holds the four as the host knows them
// (all but the cells and a_max).

@group(0) @binding(0) var<storage, read> given: array<u32>;
@group(0) @binding(1) var<storage, read> a_max: array<u32>;
@group(0) @binding(2) var<storage, read> ext: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<u32>;

@compute @workgroup_size(32, 1, 1)
fn main(@builtin(local_invocation_index) k: u32) {
    if (k >= 28u) { return; }
    let amax = bitcast<f32>(a_max[0]);
    let cell = 2.0 * max(amax, 1.0e-7);
    let fast_cell = 1.02 * bitcast<f32>(ext[0]) + 1.0e-9;
    var w = given[k];
    if (k == 2u || k == 6u) { w = bitcast<u32>(cell); }
    if (k == 12u) { w = bitcast<u32>(amax); }
    if (k == 18u || k == 25u) { w = bitcast<u32>(fast_cell); }
    out[k] = w;
}
