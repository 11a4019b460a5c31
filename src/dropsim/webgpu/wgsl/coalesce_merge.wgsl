// Coalescence, step 3 (physics/coalesce.py's merge_pairs): mutual nearest partners merge,
// the lower slot keeping the droplet: mass and momentum conserved, the droplet at the centre
// of mass, walked on the surface from the heavier one; a trail only if both were. The higher
// slot is emptied and reported (outs: 1 a slot merged away) for the pool to free.
// Slot layout as in surface.wgsl (corners, faces, hes too).

// _a is always 0: the id of the slot merged away is -1, whose bits are a NaN, which may not be
// a constant f32 (a browser's compiler refuses it), so it is made from the uniform.
struct P { n: u32, seam_mode: i32, max_walk: i32, _a: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> hes: array<f32>;
@group(0) @binding(4) var<storage, read_write> slots: array<f32>;
@group(0) @binding(5) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> partner: array<i32>;
@group(0) @binding(7) var<storage, read_write> outs: array<u32>;

const TRAIL: i32 = 2;
const FREE: i32 = 0;

//! include lib_surface.wgsl

fn sv(i: u32, o: u32) -> vec3<f32> {
    let k = 24u * i + o;
    return vec3<f32>(slots[k], slots[k + 1u], slots[k + 2u]);
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let j = partner[i];
    if (j < 0 || j < i32(i) || partner[j] != i32(i)) { return; }
    let uj = u32(j);
    let si = 24u * i;
    let sj = 24u * uj;
    let mi = slots[si + 15u];
    let mj = slots[sj + 15u];
    let m = mi + mj;
    let vel = (mi * sv(i, 6u) + mj * sv(uj, 6u)) / m;
    var src = i;
    var dst = uj;
    var ml = mj;
    if (mj > mi) {
        src = uj;
        dst = i;
        ml = mi;
    }
    let d = (points[dst].xyz - points[src].xyz) * (ml / m);
    let fsrc = bitcast<i32>(slots[24u * src + 1u]);
    let qsrc = vec2<f32>(slots[24u * src + 4u], slots[24u * src + 5u]);
    let wk = walk(fsrc, qsrc, d, vec3<f32>(0.0), vec3<f32>(0.0), p.seam_mode, p.max_walk);
    var fs = wk.f;
    var ps = wk.q;
    if (wk.status != 0) {
        fs = fsrc;
        ps = qsrc;
    }
    let x = point_on_face(fs, face_bary(fs, ps));
    slots[si + 1u] = bitcast<f32>(fs);
    slots[si + 4u] = ps.x;
    slots[si + 5u] = ps.y;
    slots[si + 12u] = x.x;
    slots[si + 13u] = x.y;
    slots[si + 14u] = x.z;
    slots[si + 6u] = vel.x;
    slots[si + 7u] = vel.y;
    slots[si + 8u] = vel.z;
    slots[si + 15u] = m;
    let fi = bitcast<i32>(slots[si + 2u]);
    let fj = bitcast<i32>(slots[sj + 2u]);
    slots[si + 2u] = bitcast<f32>(fi & fj & TRAIL);
    slots[sj + 2u] = bitcast<f32>(0);
    slots[sj + 6u] = 0.0;
    slots[sj + 7u] = 0.0;
    slots[sj + 8u] = 0.0;
    slots[sj + 15u] = 0.0;
    slots[sj] = bitcast<f32>(FREE);
    slots[sj + 22u] = bitcast<f32>(i32(p._a) - 1);
    outs[uj] = 1u;
}
