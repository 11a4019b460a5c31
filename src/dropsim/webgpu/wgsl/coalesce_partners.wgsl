// Coalescence, step 2 (physics/coalesce.py's find_partners): for every surface droplet, its
// neighbours of the same body in the grid (grid_*.wgsl: cells of edge `cell`, at least twice
// the largest contact radius, so the cells overlapping the query box are all there is to
// visit): those closer than the sum of contact radii attract it with attraction gamma
// min(w1, w2) along the line between them; the nearest closer than merge_distance times that
// sum (ties: the lower slot) is its merge partner. The force is capped at what can hold the
// droplet plus what closes its gap to the merge distance over the interval to the next
// search, against its viscous drag; it is kept in the slot's attract. A sleeper whose force
// changed wakes. Every droplet searches every time (the Warp engine's sleepers skip the
// search when nothing near them changed, which gives the same forces). The merge partner is
// chosen by the least distance since the last search, `sweep` seconds ago, the two paths
// taken straight at the droplets' velocities now (coalesce.py's swept_distance; sweep 0:
// where they are now), over at most each one's age. A slow droplet's query then reaches
// farther by twice its path (two slow droplets came apart by at most their two paths: the
// one that went farther finds the other, which learns of it by its claim,
// coalesce_claim.wgsl); the fast ones (coalesce_fast.wgsl's list) are checked after, by
// coalesce_fast_partners.wgsl. The least distance found is kept (its bits) in
// partner[cap + i].
// Slot layout as in surface.wgsl; points: xyz and contact radius; bodies as in surface.wgsl.

struct P {
    n: u32, dim: i32, cell: f32, attraction: f32,
    merge_distance: f32, interval: f32, gamma: f32, eta: f32,
    a_max: f32, sweep: f32, cap: u32, _c: f32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> slots: array<f32>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> groups: array<i32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read> starts: array<u32>;
@group(0) @binding(6) var<storage, read> counts: array<u32>;
@group(0) @binding(7) var<storage, read> sorted: array<u32>;
@group(0) @binding(8) var<storage, read_write> partner: array<i32>;   // [partners, best bits]

const SURFACE: i32 = 1;
const SLEEP: i32 = 4;
const FAST: f32 = 1.0;      // (coalesce.py's FAST: a path longer than FAST a_i is fast)

//! include lib_grid.wgsl

//! include lib_sweep.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    partner[i] = -1;
    partner[p.cap + i] = bitcast<i32>(1.0e30);
    if (bitcast<i32>(slots[s]) != SURFACE) {
        slots[s + 18u] = 0.0;
        slots[s + 19u] = 0.0;
        slots[s + 20u] = 0.0;
        return;
    }
    let old = vec3<f32>(slots[s + 18u], slots[s + 19u], slots[s + 20u]);
    let body = groups[i];
    let xi = points[i].xyz;
    let ai = points[i].w;
    let vi = vec3<f32>(slots[s + 6u], slots[s + 7u], slots[s + 8u]);
    let wi = min(p.sweep, slots[s + 16u]);
    var swept = 0.0;
    if (p.sweep > 0.0) {
        let path = length(vi) * wi;
        if (path <= FAST * ai) { swept = 2.0 * path; }
    }
    let r = ai + p.a_max + swept;
    let lo = vec3<i32>(floor((xi - vec3<f32>(r)) / p.cell));
    var hi = vec3<i32>(floor((xi + vec3<f32>(r)) / p.cell));
    // (a box wider than the grid visits each cell once)
    hi = min(hi, lo + vec3<i32>(p.dim - 1));
    var best = 1.0e30;
    var bj = -1;
    var force = vec3<f32>(0.0);
    var gap = 1.0e30;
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
                    let dx = points[j].xyz - xi;
                    let aj = points[j].w;
                    let reach = ai + aj;
                    let d2 = dot(dx, dx);
                    let sj = 24u * j;
                    let vj = vec3<f32>(slots[sj + 6u], slots[sj + 7u], slots[sj + 8u]);
                    // (over the time both have been on the surface, their ages: a trail
                    // droplet laid since the last search has not been crossed by the drop
                    // that laid it, a drop that landed since came from the air)
                    let window = min(wi, min(p.sweep, slots[sj + 16u]));
                    let met = swept_distance(dx, vj - vi, window);
                    if (d2 >= reach * reach && met >= p.merge_distance * reach) { continue; }
                    let dist = sqrt(d2);
                    if (dist > 0.0 && d2 < reach * reach) {
                        force = force + p.attraction * p.gamma * 2.0 * min(ai, aj) * dx / dist;
                        gap = min(gap, dist - p.merge_distance * reach);
                    }
                    if (met < p.merge_distance * reach) {
                        if (met < best || (met == best && i32(j) < bj)) {
                            best = met;
                            bj = i32(j);
                        }
                    }
                }
            }
        }
    }
    partner[i] = bj;
    partner[p.cap + i] = bitcast<i32>(best);
    let m = slots[s + 15u];
    let k = 40 * body;
    let gvec = vec3<f32>(bodies[k], bodies[k + 1], bodies[k + 2]);
    let hold = bodies[k + 14] * (m * length(gvec) + bodies[k + 21] * p.gamma * 2.0 * ai) +
               p.gamma * 2.0 * ai * bodies[k + 19];
    let T = p.interval;
    let cvis = bodies[k + 20] * 2.0 * ai * p.eta;
    var reach_t = 0.5 * T * T / m;
    if (cvis * T > 1.0e-4 * m) {
        let tau = m / cvis;
        reach_t = (T - tau * (1.0 - exp(-T / tau))) / cvis;
    }
    let fmax = hold + max(gap, 0.0) / reach_t;
    let fl = length(force);
    if (fl > fmax) { force = force * (fmax / fl); }
    slots[s + 18u] = force.x;
    slots[s + 19u] = force.y;
    slots[s + 20u] = force.z;
    let flags = bitcast<i32>(slots[s + 2u]);
    if ((flags & SLEEP) != 0 && any(force != old)) {
        slots[s + 2u] = bitcast<f32>(flags & ~SLEEP);
    }
}
