// Wipers (wipers.py's wipe_kernel and push): every surface droplet that a blade passed over in
// this step is pushed along the surface (across edges and seams, as the surface step walks)
// to a contact radius ahead of the blade, keeps no speed of its own, wakes, and leaves a film
// of rho film 2a times the path pushed; one pushed over an open edge is shed into the air
// with the blade's velocity. The first wiper (in order) that pushes a droplet is the one.
// Slot layout, corners, faces, hes and bodies as in surface.wgsl.
//
//   wipers: 32 words a wiper: body (i32 bits), pivot (3), axis (3), e1 (3), e2 (3), r_in,
//           r_out, film (m), then this step's motion: phi0, phi1 (rad), n0 (3), n1 (3),
//           d0 (3), dt (s) (wipers.py's WipeParams and WipeMotion)
//   outs:   4 words a slot: event (0 none, 1 pushed, 2 its mass all left as film, 3 shed
//           into the air: position and velocity are the world's), the film mass it left

struct P {
    n: u32, n_w: u32, seam_mode: i32, max_walk: i32,
    rho: f32, min_mass: f32, radius_law: i32, paper_k: f32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> hes: array<f32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read_write> slots: array<f32>;
@group(0) @binding(6) var<storage, read_write> outs: array<f32>;
@group(0) @binding(7) var<storage, read> wipers: array<f32>;
// surface.wgsl's motion (8 words a corner), read for a deforming body: a shed drop leaves
// with the surface's own velocity there too (convert.py's detach)
@group(0) @binding(8) var<storage, read> motion: array<f32>;

const SURFACE: i32 = 1;
const AIR: i32 = 2;
const PINNED: i32 = 1;
const SLEEP: i32 = 4;
const LEFT_BORDER: i32 = 1;
const PI: f32 = 3.141592653589793;
//! include lib_shape.wgsl
//! include lib_surface.wgsl

//! include lib_bodies.wgsl
//! include lib_motion.wgsl
fn wv3(w: u32, o: u32) -> vec3<f32> {
    let k = 32u * w + o;
    return vec3<f32>(wipers[k], wipers[k + 1u], wipers[k + 2u]);
}
fn wf(w: u32, o: u32) -> f32 { return wipers[32u * w + o]; }

// x taken into (-pi, pi] (wipers.py's _wrap)
fn wrap(x: f32) -> f32 {
    var y = x - 6.283185307179586 * floor((x + PI) / 6.283185307179586);
    if (y <= -PI) { y = y + 6.283185307179586; }
    return y;
}

// droplet i (at object point x, on body b) pushed ahead of blade w if the blade passed over
// it in this step; true if it was
fn push(i: u32, x: vec3<f32>, b: i32, w: u32) -> bool {
    let pivot = wv3(w, 1u);
    let axis = wv3(w, 4u);
    let e1 = wv3(w, 7u);
    let e2 = wv3(w, 10u);
    let r_in = wf(w, 13u);
    let r_out = wf(w, 14u);
    let phi0 = wf(w, 16u);
    let phi1 = wf(w, 17u);
    let dt = wf(w, 27u);
    let swing = phi1 - phi0;
    let rel = x - pivot;
    let along = dot(rel, axis);
    let ra = rel - along * axis;
    let rho2 = dot(ra, ra);
    if (rho2 < r_in * r_in || rho2 > r_out * r_out || rho2 <= 0.0) { return false; }
    let s = sign(swing);
    // first the wedge the blade swept, widened by the largest lead (2 cm), from its sides
    if (abs(swing) < 1.5 && (dot(ra, wv3(w, 18u)) < -0.02 || dot(ra, wv3(w, 21u)) >= 0.02 ||
                            dot(ra, wv3(w, 24u)) < 0.0)) { return false; }
    let rho = sqrt(rho2);
    let psi = phi0 + wrap(atan2(dot(ra, e2), dot(ra, e1)) - phi0);
    let k = 24u * i;
    let m = slots[k + 15u];
    let a = shape_contact_radius(m, p.rho, bf(b, 15), bf(b, 16),
                                 p.radius_law, p.paper_k);
    let lead = min(a, 0.02) / rho;                     // ahead of the blade by a contact radius
    if (s * (psi - phi0) < -lead || s * (psi - phi1) >= lead) { return false; }
    let turn = phi1 + s * lead - psi;
    let goal = pivot + rotate_about(axis, turn, rel);
    // along the surface to there
    let f = bitcast<i32>(slots[k + 1u]);
    let q = vec2<f32>(slots[k + 4u], slots[k + 5u]);
    let n = interp_normal(f, face_bary(f, q));
    let d = transport(tangent(goal - x, n), n, face_normal(f));
    let wk = walk(f, q, d, vec3<f32>(0.0), vec3<f32>(0.0), p.seam_mode, p.max_walk);
    let l2 = face_bary(wk.f, wk.q);
    let x2 = point_on_face(wk.f, l2);
    let n2 = interp_normal(wk.f, l2);
    var vb = cross(axis * (swing / dt), x2 - pivot);
    vb = vb - dot(vb, n2) * n2;
    // the film left over the width wiped and the path pushed
    let dm = p.rho * wf(w, 15u) * 2.0 * a * length(x2 - x);
    let o = 4u * i;
    if (m - dm <= p.min_mass) {
        outs[o] = 2.0;
        outs[o + 1u] = m;
        return true;
    }
    var mm = m;
    if (dm > 0.0) {
        mm = m - dm;
        slots[k + 15u] = mm;
        outs[o + 1u] = dm;
    }
    slots[k + 9u] = 0.0;
    slots[k + 10u] = 0.0;
    slots[k + 11u] = 0.0;
    slots[k + 2u] = bitcast<f32>(bitcast<i32>(slots[k + 2u]) & ~(PINNED | SLEEP));
    if (wk.status == LEFT_BORDER) {    // pushed over the glass's edge: shed, off with the blade
        // (convert.py's detach with no pull: from the point, a sphere's radius off it)
        let r_sphere = pow(3.0 * mm / (4.0 * PI * p.rho), 1.0 / 3.0);
        let pos = rot_mul(b, x2 + r_sphere * n2) + bv3(b, 31);
        var own = vec3<f32>(0.0);
        if (bf(b, 37) != 0.0) { own = corner_motion(wk.f, l2, 0u); }
        let vel = rot_mul(b, vb + cross(bv3(b, 6), x2) + own) + bv3(b, 34);
        slots[k] = bitcast<f32>(AIR);                  // (its face and uv kept, as Warp's)
        slots[k + 12u] = pos.x;
        slots[k + 13u] = pos.y;
        slots[k + 14u] = pos.z;
        slots[k + 6u] = vel.x;
        slots[k + 7u] = vel.y;
        slots[k + 8u] = vel.z;
        outs[o] = 3.0;
        return true;
    }
    slots[k + 1u] = bitcast<f32>(wk.f);
    slots[k + 4u] = wk.q.x;
    slots[k + 5u] = wk.q.y;
    slots[k + 12u] = x2.x;
    slots[k + 13u] = x2.y;
    slots[k + 14u] = x2.z;
    slots[k + 6u] = 0.0;
    slots[k + 7u] = 0.0;
    slots[k + 8u] = 0.0;
    outs[o] = 1.0;
    return true;
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let o = 4u * i;
    outs[o] = 0.0;
    outs[o + 1u] = 0.0;
    let k = 24u * i;
    if (bitcast<i32>(slots[k]) != SURFACE) { return; }
    let b = face_body(bitcast<i32>(slots[k + 1u]));
    let x = vec3<f32>(slots[k + 12u], slots[k + 13u], slots[k + 14u]);
    for (var w = 0u; w < p.n_w; w++) {
        if (bitcast<i32>(wipers[32u * w]) == b && wf(w, 17u) != wf(w, 16u)) {
            if (push(i, x, b, w)) { return; }
        }
    }
}
