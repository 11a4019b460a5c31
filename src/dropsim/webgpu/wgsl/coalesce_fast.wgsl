// Coalescence, step 1b (the fast list of physics/coalesce.py's grid_points), with the sweep
// on: the fast droplets, those whose path since the last search (their velocity times the
// sweep, at most their age: the time on the surface) is longer than FAST times their contact
// radius (coalesce.py's FAST), listed in fast[1..] with their count in fast[0] (an integer
// atomic; the list's order does not matter: a partner is chosen by the least distance, then
// the lowest slot). coalesce_fast_partners.wgsl checks every surface droplet against this
// list (the Warp engine queries a BVH of the paths' boxes: the same pairs). Slot layout as in
// surface.wgsl; points: xyz and contact radius.

struct P { n: u32, sweep: f32, _a: u32, _b: u32 }

const FAST: f32 = 1.0;

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> groups: array<i32>;
@group(0) @binding(4) var<storage, read_write> fast: array<atomic<u32>>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    if (groups[i] < 0) { return; }
    let s = 24u * i;
    let w = min(p.sweep, slots[s + 16u]);
    let v = vec3<f32>(slots[s + 6u], slots[s + 7u], slots[s + 8u]);
    if (length(v) * w <= FAST * points[i].w) { return; }
    let k = atomicAdd(&fast[0], 1u);
    atomicStore(&fast[k + 1u], i);
}
