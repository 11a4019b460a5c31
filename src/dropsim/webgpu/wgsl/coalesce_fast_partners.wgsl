// Coalescence, step 2a (physics/coalesce.py's fast_candidates), with the sweep on and fast
// droplets listed (coalesce_fast.wgsl: their count in fast[0], their slots after it): every
// surface droplet against each fast one of its body, the least distance since the last
// search (the two paths taken straight at their velocities now over the sweep, at most each
// one's age), kept as its merge partner where it is within the merge distance and nearer
// (then a lower slot) than the partner coalesce_partners.wgsl found in the grid. The order in
// which candidates are met does not matter. partner: the partners, then (from cap) the bits
// of each one's least distance. Slot layout as in surface.wgsl; points: xyz and radius.

struct P { n: u32, cap: u32, sweep: f32, merge_distance: f32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> groups: array<i32>;
@group(0) @binding(4) var<storage, read> fast: array<u32>;
@group(0) @binding(5) var<storage, read_write> partner: array<i32>;

//! include lib_sweep.wgsl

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
    var bj = partner[i];
    var best = bitcast<f32>(partner[p.cap + i]);
    let n_fast = fast[0];
    for (var k = 0u; k < n_fast; k++) {
        let j = fast[k + 1u];
        if (j == i || groups[j] != body) { continue; }
        let sj = 24u * j;
        let vj = vec3<f32>(slots[sj + 6u], slots[sj + 7u], slots[sj + 8u]);
        let reach = ai + points[j].w;
        let window = min(wi, min(p.sweep, slots[sj + 16u]));
        let met = swept_distance(points[j].xyz - xi, vj - vi, window);
        if (met < p.merge_distance * reach && (met < best || (met == best && i32(j) < bj))) {
            best = met;
            bj = i32(j);
        }
    }
    partner[i] = bj;
    partner[p.cap + i] = bitcast<i32>(best);
}
