// Coalescence, step 1b (the fast list of physics/coalesce.py's grid_points), with the sweep
// on: the fast droplets, those whose path since the last search (their velocity times the
// sweep, at most their age: the time on the surface) is longer than FAST times their contact
// radius (coalesce.py's FAST), counted in fast[0] and listed in fast[1..] (an integer atomic;
// the list's order does not matter: a partner is chosen by the least distance, then the
// lowest slot). The Warp engine puts their paths' boxes (widened by merge_distance times the
// radius) in a BVH; here each fast droplet's box centre goes in a second grid
// (fast_points, fast_groups: the body, -1 for a slot that is not fast), whose cells are at
// least as wide as the widest box of any surface droplet (ext[0], its bits: every box
// then spans at most two cells an axis). coalesce_fast_partners.wgsl queries that grid with
// each droplet's own box: the same candidates as the BVH's, or more, and the same partners.
// Slot layout as in surface.wgsl; points: xyz and contact radius.

struct P { n: u32, sweep: f32, merge_distance: f32, _b: u32 }

const FAST: f32 = 1.0;

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> groups: array<i32>;
@group(0) @binding(4) var<storage, read_write> fast: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> fast_points: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> fast_groups: array<i32>;
@group(0) @binding(7) var<storage, read_write> ext: array<atomic<u32>>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    fast_groups[i] = -1;
    let b = groups[i];
    if (b < 0) { return; }
    let s = 24u * i;
    let w = min(p.sweep, slots[s + 16u]);
    let v = vec3<f32>(slots[s + 6u], slots[s + 7u], slots[s + 8u]);
    let x = points[i].xyz;
    let a = points[i].w;
    let d = abs(w * v);
    atomicMax(&ext[0], bitcast<u32>(max(d.x, max(d.y, d.z)) + 2.0 * p.merge_distance * a));
    if (length(v) * w <= FAST * a) { return; }
    fast_groups[i] = b;
    fast_points[i] = vec4<f32>(x - 0.5 * w * v, 0.0);
    let k = atomicAdd(&fast[0], 1u);
    atomicStore(&fast[k + 1u], i);
}
