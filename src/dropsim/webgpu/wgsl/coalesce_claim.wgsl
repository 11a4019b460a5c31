// Coalescence, step 2b (physics/coalesce.py's claim_least, claim_lowest, claimed_partner),
// run with the sweep on: a fast droplet's search does not reach a slow one it ran
// past, but the slow one finds it, so each droplet's partner learns who chose it. mode 0: the
// least distance at which one chose it; mode 1: the lowest slot that chose it at that
// distance; mode 2: each droplet's partner, the nearer (then the lower slot) of the one it
// found and the one that chose it, into eff (coalesce_merge.wgsl's partners). Where every pair
// is found from both sides this changes nothing. WGSL has no float atomics: the distances are
// non-negative floats, whose bits order as u32; both claims are kept inverted (~x) with
// atomicMax, so that a buffer cleared to zero means no claim.

struct P { n: u32, mode: u32, cap: u32, _b: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> partner: array<i32>;   // [partners, best bits]
@group(0) @binding(2) var<storage, read_write> claim_met: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> claim_slot: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> eff: array<i32>;

fn best(i: u32) -> f32 { return bitcast<f32>(partner[p.cap + i]); }

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let j = partner[i];
    if (p.mode == 0u) {
        if (j >= 0) { atomicMax(&claim_met[j], ~bitcast<u32>(best(i))); }
        return;
    }
    if (p.mode == 1u) {
        if (j >= 0 && ~bitcast<u32>(best(i)) == atomicLoad(&claim_met[j])) {
            atomicMax(&claim_slot[j], ~i);
        }
        return;
    }
    var e = j;
    let c = atomicLoad(&claim_slot[i]);
    if (c != 0u) {
        let ci = i32(~c);
        let cm = bitcast<f32>(~atomicLoad(&claim_met[i]));
        let m = best(i);
        if (j < 0 || cm < m || (cm == m && ci < j)) { e = ci; }
    }
    eff[i] = e;
}
