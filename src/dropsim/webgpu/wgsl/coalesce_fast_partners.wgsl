// Coalescence, step 2a (physics/coalesce.py's fast_candidates), with the sweep on: every
// surface droplet against the fast ones of its body whose boxes may overlap its own (the
// box of its path since the last search, widened by merge_distance times its radius), found
// in the grid of the fast droplets' box centres (coalesce_fast.wgsl; cells of edge `cell`,
// at least the widest box, so a box that overlaps droplet i's has its centre within half a
// cell of i's box): the least distance since the last search (the two paths taken straight
// at their velocities now over the sweep, at most each one's age), kept as its merge partner
// where it is within the merge distance and nearer (then a lower slot) than the partner
// coalesce_partners.wgsl found in the grid. The order in which candidates are met does not
// matter. partner: the partners, then (from cap) the bits of each one's least distance.
// Slot layout as in surface.wgsl; points: xyz and radius; starts, counts, sorted: the fast
// grid (grid_*.wgsl).

struct P {
    n: u32, cap: u32, sweep: f32, merge_distance: f32,
    dim: i32, cell: f32, _a: u32, _b: u32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> groups: array<i32>;
@group(0) @binding(4) var<storage, read> starts: array<u32>;
@group(0) @binding(5) var<storage, read> counts: array<u32>;
@group(0) @binding(6) var<storage, read> sorted: array<u32>;
@group(0) @binding(7) var<storage, read_write> partner: array<i32>;

//! include lib_sweep.wgsl

//! include lib_grid.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let body = groups[i];
    if (body < 0) { return; }
    let s = 24u * i;
    let xi = points[i].xyz;
    let ai = points[i].w;
    let vi = vec3<f32>(slots[s + 6u], slots[s + 7u], slots[s + 8u]);
    let wi = min(p.sweep, slots[s + 16u]);
    let y = xi - wi * vi;
    let e = p.merge_distance * ai + 0.5 * p.cell;
    let lo = vec3<i32>(floor((min(xi, y) - vec3<f32>(e)) / p.cell));
    var hi = vec3<i32>(floor((max(xi, y) + vec3<f32>(e)) / p.cell));
    hi = min(hi, lo + vec3<i32>(p.dim - 1));     // (a box wider than the grid: each cell once)
    var bj = partner[i];
    var best = bitcast<f32>(partner[p.cap + i]);
    let d = p.dim;
    for (var cz = lo.z; cz <= hi.z; cz++) {
        for (var cy = lo.y; cy <= hi.y; cy++) {
            for (var cx = lo.x; cx <= hi.x; cx++) {
                let c = cell_index(cx, cy, cz, d);
                let s0 = starts[c];
                let cnt = counts[c];
                for (var k = 0u; k < cnt; k++) {
                    let j = sorted[s0 + k];
                    if (j == i || groups[j] != body) { continue; }
                    let sj = 24u * j;
                    let vj = vec3<f32>(slots[sj + 6u], slots[sj + 7u], slots[sj + 8u]);
                    let reach = ai + points[j].w;
                    let window = min(wi, min(p.sweep, slots[sj + 16u]));
                    let met = swept_distance(points[j].xyz - xi, vj - vi, window);
                    if (met < p.merge_distance * reach &&
                        (met < best || (met == best && i32(j) < bj))) {
                        best = met;
                        bj = i32(j);
                    }
                }
            }
        }
    }
    partner[i] = bj;
    partner[p.cap + i] = bitcast<i32>(best);
}
