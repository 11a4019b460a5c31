// The surface step (physics/surface.py, walk.py, forces.py, evaporate.py; docs/method.md,
// "The surface step"): one invocation a slot. Forces from gravity (with the body's own
// acceleration), the rotating frame's terms and the wind's drag on the cap; the normal force
// and detachment; pinning (static friction and Furmidge retention); the implicit update of
// kinetic friction and viscosity with Coriolis as an exact rotation about the normal (Strang
// halves); adaptive substeps; the walk across edges (hinge rotation) and seams (the twin
// point, the half-edge's rotation or the paper's eq. 24) with the velocity carried by parallel
// transport; the spin correction; evaporation, the wetness film, sleeping and trail requests.
//
// Buffers (32-bit words; ints as their bits):
//   corners: 8 a corner (3 a face): pos (3), uv (2), normal (3)
//   faces:  36 a face: normal (3), T (3), B (3), shape II (4, row-major), J (6, row-major
//           3x2), pinv (6, row-major 2x3), body, then per edge c: nbr, nbr_corner, border
//   hes:    20 a border half-edge: face, corner, twin, uv a (2), uv b (2), twin uv a (2),
//           twin uv b (2), hinge rotation (9, row-major)
//   bodies: 40 a body: gravity (3), wind (3), omega (3), alpha (3), serial, mu_k, mu_s,
//           cap_factor, sin, cos, theta, delta_cos, beta, adhesion, rot (9), trans (3),
//           lin_vel (3), 0 (object-frame vectors but rot, trans, lin_vel)
//   slots:  24 a slot, read and written: phase, face, flags, sleep_serial, uv (2), v (3),
//           accel (3), position (3), mass, age, trail_acc, attract (3), evaporated (this
//           step's), id, 0
//   out:     8 a slot: event (0 none, 1 detached: position and velocity are the world's,
//           2 evaporated away, 3 joined the film), trail count, face, uv (2), back (3)
// Mass is float32 here (the Warp engine keeps float64): the pool's mass budget is kept by
// the host from the events.

struct P {
    dt: f32, rho: f32, gamma: f32, eta: f32,
    rho_air: f32, cd: f32, radius_law: i32, paper_k: f32,
    seam_mode: i32, rest_speed: f32, trail_speed: f32, trail_count: i32,
    trail_min_mass: f32, trail_spacing: f32, evaporation: f32, min_mass: f32,
    max_walk: i32, film_mass: f32, film_age: f32, sleep: i32,
    substep_length: f32, substep_floor: f32, substep_curvature: f32, max_substeps: i32,
    n: u32, _a: u32, _b: u32, _c: u32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> hes: array<f32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read_write> slots: array<f32>;
@group(0) @binding(6) var<storage, read_write> outs: array<f32>;

const FREE: i32 = 0;
const SURFACE: i32 = 1;
const AIR: i32 = 2;
const PINNED: i32 = 1;
const TRAIL: i32 = 2;
const SLEEP: i32 = 4;
const MOVING: i32 = 0;
const STOPPED: i32 = 1;
const PINNED_AT_REST: i32 = 2;
const LEFT: i32 = 3;
const SEAM_CARRY: i32 = 0;
const RADIUS_PAPER: i32 = 1;
const PI: f32 = 3.141592653589793;

// ---------------------------------------------------------------- model access
fn cpos(f: i32, k: i32) -> vec3<f32> {
    let b = 8 * (3 * f + k);
    return vec3<f32>(corners[b], corners[b + 1], corners[b + 2]);
}
fn cuv(f: i32, k: i32) -> vec2<f32> {
    let b = 8 * (3 * f + k);
    return vec2<f32>(corners[b + 3], corners[b + 4]);
}
fn cnrm(f: i32, k: i32) -> vec3<f32> {
    let b = 8 * (3 * f + k);
    return vec3<f32>(corners[b + 5], corners[b + 6], corners[b + 7]);
}
fn fv3(f: i32, o: i32) -> vec3<f32> {
    let b = 36 * f + o;
    return vec3<f32>(faces[b], faces[b + 1], faces[b + 2]);
}
fn fint(f: i32, o: i32) -> i32 { return bitcast<i32>(faces[36 * f + o]); }
fn face_normal(f: i32) -> vec3<f32> { return fv3(f, 0); }
fn face_body(f: i32) -> i32 { return fint(f, 25); }
fn nbr(f: i32, c: i32) -> i32 { return fint(f, 26 + 3 * c); }
fn nbr_corner(f: i32, c: i32) -> i32 { return fint(f, 27 + 3 * c); }
fn border(f: i32, c: i32) -> i32 { return fint(f, 28 + 3 * c); }
fn J_mul(f: i32, w: vec2<f32>) -> vec3<f32> {
    let b = 36 * f + 13;
    return vec3<f32>(faces[b] * w.x + faces[b + 1] * w.y, faces[b + 2] * w.x + faces[b + 3] * w.y,
                     faces[b + 4] * w.x + faces[b + 5] * w.y);
}
fn pinv_mul(f: i32, d: vec3<f32>) -> vec2<f32> {
    let b = 36 * f + 19;
    return vec2<f32>(faces[b] * d.x + faces[b + 1] * d.y + faces[b + 2] * d.z,
                     faces[b + 3] * d.x + faces[b + 4] * d.y + faces[b + 5] * d.z);
}
fn hint(h: i32, o: i32) -> i32 { return bitcast<i32>(hes[20 * h + o]); }
fn hv2(h: i32, o: i32) -> vec2<f32> { return vec2<f32>(hes[20 * h + o], hes[20 * h + o + 1]); }
fn he_rot_mul(h: i32, v: vec3<f32>) -> vec3<f32> {
    let b = 20 * h + 11;
    return vec3<f32>(hes[b] * v.x + hes[b + 1] * v.y + hes[b + 2] * v.z,
                     hes[b + 3] * v.x + hes[b + 4] * v.y + hes[b + 5] * v.z,
                     hes[b + 6] * v.x + hes[b + 7] * v.y + hes[b + 8] * v.z);
}
fn bv3(b: i32, o: i32) -> vec3<f32> {
    let k = 40 * b + o;
    return vec3<f32>(bodies[k], bodies[k + 1], bodies[k + 2]);
}
fn bf(b: i32, o: i32) -> f32 { return bodies[40 * b + o]; }
fn rot_mul(b: i32, v: vec3<f32>) -> vec3<f32> {
    let k = 40 * b + 22;
    return vec3<f32>(bodies[k] * v.x + bodies[k + 1] * v.y + bodies[k + 2] * v.z,
                     bodies[k + 3] * v.x + bodies[k + 4] * v.y + bodies[k + 5] * v.z,
                     bodies[k + 6] * v.x + bodies[k + 7] * v.y + bodies[k + 8] * v.z);
}

// ---------------------------------------------------------------- geometry
fn cross2(a: vec2<f32>, b: vec2<f32>) -> f32 { return a.x * b.y - a.y * b.x; }

fn barycentric(q: vec2<f32>, a: vec2<f32>, b: vec2<f32>, c: vec2<f32>) -> vec3<f32> {
    let area = cross2(b - a, c - a);
    if (area == 0.0) { return vec3<f32>(1.0, 0.0, 0.0); }
    let l0 = cross2(b - q, c - q) / area;
    let l1 = cross2(c - q, a - q) / area;
    return vec3<f32>(l0, l1, 1.0 - l0 - l1);
}
fn face_bary(f: i32, q: vec2<f32>) -> vec3<f32> {
    return barycentric(q, cuv(f, 0), cuv(f, 1), cuv(f, 2));
}
fn interp_normal(f: i32, l: vec3<f32>) -> vec3<f32> {
    return normalize(l.x * cnrm(f, 0) + l.y * cnrm(f, 1) + l.z * cnrm(f, 2));
}
fn point_on_face(f: i32, l: vec3<f32>) -> vec3<f32> {
    return l.x * cpos(f, 0) + l.y * cpos(f, 1) + l.z * cpos(f, 2);
}
fn normal_curvature(f: i32, d: vec3<f32>) -> f32 {
    let x = vec2<f32>(dot(d, fv3(f, 3)), dot(d, fv3(f, 6)));
    let b = 36 * f + 9;
    let Sx = vec2<f32>(faces[b] * x.x + faces[b + 1] * x.y, faces[b + 2] * x.x + faces[b + 3] * x.y);
    return dot(x, Sx);
}
fn tangent(v: vec3<f32>, n: vec3<f32>) -> vec3<f32> { return v - dot(v, n) * n; }
fn keep_speed_tangent(v: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let s = length(v);
    let t = tangent(v, n);
    let lt = length(t);
    if (lt > 1.0e-20) { return t * (s / lt); }
    return vec3<f32>(0.0);
}
// rotation of v about unit axis k by angle ang
fn rotate_about(k: vec3<f32>, ang: f32, v: vec3<f32>) -> vec3<f32> {
    let c = cos(ang);
    let s = sin(ang);
    return v * c + cross(k, v) * s + k * (dot(k, v) * (1.0 - c));
}
fn transport(v: vec3<f32>, n_from: vec3<f32>, n_to: vec3<f32>) -> vec3<f32> {
    let c = dot(n_from, n_to);
    let ax = cross(n_from, n_to);
    if (c < -0.999) { return keep_speed_tangent(v, n_to); }
    return v * c + cross(ax, v) + ax * (dot(ax, v) / (1.0 + c));
}
fn radius_of_curvature(f: i32) -> f32 {
    let b = 36 * f + 9;
    let k = sqrt(faces[b] * faces[b] + faces[b + 1] * faces[b + 1] + faces[b + 2] * faces[b + 2] +
                 faces[b + 3] * faces[b + 3]);
    return 1.0 / max(k, 1.0e-6);
}

struct Walk { f: i32, q: vec2<f32>, v: vec3<f32>, u: vec3<f32>, status: i32 }

fn walk(f0: i32, p0: vec2<f32>, d0: vec3<f32>, v0: vec3<f32>, u0: vec3<f32>) -> Walk {
    var f = f0;
    var q = p0;
    var d = d0;
    var v = v0;
    var u = u0;
    var status = 2;
    var entry = -1;
    for (var it = 0; it < p.max_walk; it++) {
        let a = cuv(f, 0);
        let b = cuv(f, 1);
        let c = cuv(f, 2);
        let n = face_normal(f);
        let L = length(d);
        let dt3 = tangent(d, n);
        let lt = length(dt3);
        if (lt > 1.0e-30) { d = dt3 * (L / lt); }
        let duv = pinv_mul(f, d);
        let q1 = q + duv;
        let l1 = barycentric(q1, a, b, c);
        if (l1.x >= 0.0 && l1.y >= 0.0 && l1.z >= 0.0) {
            q = q1;
            status = 0;
            break;
        }
        let l0 = barycentric(q, a, b, c);
        var best = 2.0;
        var kb = -1;
        for (var k = 0; k < 3; k++) {
            if (l1[k] < 0.0 && k != entry) {
                let den = l0[k] - l1[k];
                var t = 0.0;
                if (den > 0.0) { t = clamp(l0[k] / den, 0.0, 1.0); }
                if (t < best) {
                    best = t;
                    kb = k;
                }
            }
        }
        if (kb < 0) {
            q = q1;
            status = 0;
            break;
        }
        let t = best;
        let P = q + t * duv;
        let ce = (kb + 1) % 3;
        var rest = d * (1.0 - t);
        let nb = nbr(f, ce);
        if (nb >= 0) {
            let e = cpos(f, (ce + 1) % 3) - cpos(f, ce);
            let kx = normalize(e);
            let n2 = face_normal(nb);
            let ang = atan2(dot(cross(n, n2), kx), dot(n, n2));
            rest = rotate_about(kx, ang, rest);
            v = rotate_about(kx, ang, v);
            u = rotate_about(kx, ang, u);
            entry = (nbr_corner(f, ce) + 2) % 3;
            f = nb;
            q = P;
        } else {
            let h = border(f, ce);
            let tw = hint(h, 2);
            if (tw < 0) {
                q = P;
                status = 1;
                break;
            }
            let ua = hv2(h, 3);
            let e2 = hv2(h, 5) - ua;
            let s = clamp(dot(P - ua, e2) / dot(e2, e2), 0.0, 1.0);
            let ta = hv2(h, 7);
            let P2 = ta + s * (hv2(h, 9) - ta);
            let nf = hint(tw, 0);
            if (p.seam_mode == SEAM_CARRY) {
                rest = he_rot_mul(h, rest);
                v = he_rot_mul(h, v);
                u = he_rot_mul(h, u);
            } else {
                rest = J_mul(nf, duv * (1.0 - t));
                v = J_mul(nf, pinv_mul(f, v));
                u = J_mul(nf, pinv_mul(f, u));
            }
            entry = (hint(tw, 1) + 2) % 3;
            f = nf;
            q = P2;
        }
        d = rest;
    }
    return Walk(f, q, v, u, status);
}

// ---------------------------------------------------------------- the laws
fn contact_radius(m: f32, b: i32) -> f32 {
    if (p.radius_law == RADIUS_PAPER) { return p.paper_k * m; }
    let vol = m / p.rho;
    return pow(vol / bf(b, 15), 1.0 / 3.0) * bf(b, 16);
}
fn wind_drag(a: f32, b: i32, n: vec3<f32>, rel: vec3<f32>) -> vec3<f32> {
    let wind = bv3(b, 3);
    if (dot(wind, n) > 0.0) { return vec3<f32>(0.0); }
    let th = bf(b, 18);
    let st = bf(b, 16);
    let ct = bf(b, 17);
    let Rr = a / st;
    let side = Rr * Rr * (th - st * ct);
    let top = PI * a * a;
    let rn = dot(rel, n);
    let rt = rel - rn * n;
    return 0.5 * p.rho_air * p.cd * length(rel) * (side * rt + top * rn * n);
}
fn spin_accel(w: vec3<f32>, al: vec3<f32>, x: vec3<f32>) -> vec3<f32> {
    return -cross(w, cross(w, x)) - cross(al, x);
}
fn frame_accel(x: vec3<f32>, v: vec3<f32>, n: vec3<f32>, b: i32) -> vec3<f32> {
    let w = bv3(b, 6);
    let wt = w - dot(w, n) * n;
    return spin_accel(w, bv3(b, 9), x) - 2.0 * cross(wt, v);
}
fn external_force(mf: f32, x: vec3<f32>, v: vec3<f32>, a: f32, b: i32, n: vec3<f32>) -> vec3<f32> {
    let rel = bv3(b, 3) - cross(bv3(b, 6), x) - v;
    return mf * (bv3(b, 0) + frame_accel(x, v, n, b)) + wind_drag(a, b, n, rel);
}

// ---------------------------------------------------------------- slots
fn si(i: u32, o: u32) -> i32 { return bitcast<i32>(slots[24u * i + o]); }
fn set_si(i: u32, o: u32, x: i32) { slots[24u * i + o] = bitcast<f32>(x); }
fn sv3(i: u32, o: u32) -> vec3<f32> {
    let k = 24u * i + o;
    return vec3<f32>(slots[k], slots[k + 1u], slots[k + 2u]);
}
fn set_sv3(i: u32, o: u32, x: vec3<f32>) {
    let k = 24u * i + o;
    slots[k] = x.x;
    slots[k + 1u] = x.y;
    slots[k + 2u] = x.z;
}

fn detach(i: u32, f: i32, q: vec2<f32>, v: vec3<f32>, pull: f32, m: f32, b: i32, h: f32) {
    let l = face_bary(f, q);
    let n = interp_normal(f, l);
    let x = point_on_face(f, l);
    let r_sphere = pow(3.0 * m / (4.0 * PI * p.rho), 1.0 / 3.0);
    let vn = max(pull, 0.0) / m * h;
    set_si(i, 0u, AIR);
    set_sv3(i, 12u, rot_mul(b, x + r_sphere * n) + bv3(b, 31));
    set_sv3(i, 6u, rot_mul(b, v + vn * n + cross(bv3(b, 6), x)) + bv3(b, 34));
    set_si(i, 2u, si(i, 2u) & ~PINNED);
    outs[8u * i] = 1.0;
}

struct Sub { f: i32, q: vec2<f32>, v: vec3<f32>, drive: vec3<f32>, event: i32 }

fn substep(i: u32, f: i32, q: vec2<f32>, v: vec3<f32>, h: f32, m: f32, a: f32) -> Sub {
    let b = face_body(f);
    let w = 2.0 * a;
    let l = face_bary(f, q);
    let n = interp_normal(f, l);
    let x = point_on_face(f, l);
    let fe = external_force(m, x, v, a, b, n);
    let speed = length(v);
    var kn = 0.0;
    if (speed > 0.0) { kn = normal_curvature(f, v / speed); }
    let fN = -dot(fe, n) + bf(b, 21) * p.gamma * 2.0 * a - kn * m * speed * speed;
    if (fN < 0.0) {
        detach(i, f, q, v, -fN, m, b, h);
        return Sub(f, q, v, vec3<f32>(0.0), LEFT);
    }
    let ft = tangent(fe + sv3(i, 18u), n);
    let f0 = p.gamma * w * bf(b, 19);
    if (speed <= p.rest_speed) {
        let hold = bf(b, 14) * fN + p.gamma * w * bf(b, 19);
        if (length(ft) <= hold) { return Sub(f, q, vec3<f32>(0.0), ft / m, PINNED_AT_REST); }
    }
    let fc = f0 + bf(b, 13) * max(fN, 0.0);
    let visc = bf(b, 20) * w * p.eta;
    let half = -dot(bv3(b, 6), n) * h;
    var vstar = v;
    if (half != 0.0) { vstar = vstar * cos(half) + cross(n, vstar) * sin(half); }
    vstar = vstar + ft * (h / m);
    if (half != 0.0) { vstar = vstar * cos(half) + cross(n, vstar) * sin(half); }
    let s_star = length(vstar);
    var vnew = vec3<f32>(0.0);
    var event = STOPPED;
    if (s_star > fc * h / m) {
        vnew = vstar * ((1.0 - fc * h / (m * s_star)) / (1.0 + visc * h / m));
        event = MOVING;
    }
    let d = 0.5 * (v + vnew) * h;
    if (length(d) <= 0.0) { return Sub(f, q, vnew, ft / m, event); }
    let nf = face_normal(f);
    let wk = walk(f, q, transport(d, n, nf), transport(vnew, n, nf), vec3<f32>(0.0));
    let l2 = face_bary(wk.f, wk.q);
    let n2 = interp_normal(wk.f, l2);
    var v2 = transport(wk.v, face_normal(wk.f), n2);
    let om = bv3(b, 6);
    let al = bv3(b, 9);
    if (event == MOVING && (length(om) > 0.0 || length(al) > 0.0)) {
        let x2 = point_on_face(wk.f, l2);
        let c0 = transport(tangent(spin_accel(om, al, x), n), n, n2);
        let c1 = tangent(spin_accel(om, al, x2), n2);
        v2 = v2 + 0.5 * h * (c1 - c0);
    }
    if (wk.status == 1) {
        detach(i, wk.f, wk.q, v2, 0.0, m, face_body(wk.f), h);
        return Sub(wk.f, wk.q, v2, vec3<f32>(0.0), LEFT);
    }
    return Sub(wk.f, wk.q, v2, ft / m, event);
}

fn substeps_for(f: i32, speed: f32, drive: f32, dt: f32, a: f32) -> i32 {
    let L = speed * dt + 0.5 * drive * dt * dt;
    let lim = min(max(p.substep_length * a, p.substep_floor),
                  p.substep_curvature * radius_of_curvature(f));
    let n = i32(ceil(L / max(lim, 1.0e-9)));
    return clamp(n, 1, p.max_substeps);
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let o = 8u * i;
    for (var k = 0u; k < 8u; k++) { outs[o + k] = 0.0; }
    slots[24u * i + 21u] = 0.0;
    if (si(i, 0u) != SURFACE) { return; }
    let dt = p.dt;
    var f = si(i, 1u);
    var q = vec2<f32>(slots[24u * i + 4u], slots[24u * i + 5u]);
    var v = sv3(i, 6u);
    let b = face_body(f);
    let was_pinned = (si(i, 2u) & PINNED) != 0;
    slots[24u * i + 16u] = slots[24u * i + 16u] + dt;
    // the wetness film: a small, old trail droplet leaves the pool
    if (p.film_mass > 0.0 && (si(i, 2u) & TRAIL) != 0 && slots[24u * i + 15u] < p.film_mass &&
        slots[24u * i + 16u] > p.film_age) {
        outs[o] = 3.0;
        return;
    }
    if ((si(i, 2u) & SLEEP) != 0) {
        if (p.sleep == 1 && bitcast<i32>(bodies[40 * b + 12]) == si(i, 3u)) {
            slots[24u * i + 17u] = 0.0;
            return;
        }
        set_si(i, 2u, si(i, 2u) & ~SLEEP);
    }
    var a = contact_radius(slots[24u * i + 15u], b);
    if (p.evaporation > 0.0) {
        let m0 = slots[24u * i + 15u];
        let dm = p.evaporation * a * dt;
        if (m0 - dm < p.min_mass) {
            slots[24u * i + 21u] = m0;
            outs[o] = 2.0;
            return;
        }
        slots[24u * i + 21u] = dm;
        slots[24u * i + 15u] = m0 - dm;
        a = contact_radius(slots[24u * i + 15u], b);
    }
    let m = slots[24u * i + 15u];
    let n0 = interp_normal(f, face_bary(f, q));
    v = keep_speed_tangent(v, n0);
    let speed0 = length(v);
    var nsub = 1;
    if (speed0 > p.rest_speed || (si(i, 2u) & PINNED) == 0) {
        nsub = substeps_for(f, speed0, length(sv3(i, 9u)), dt, a);
    }
    let h = dt / f32(nsub);
    var path = 0.0;
    var fast = 0.0;
    var drive = vec3<f32>(0.0);
    var event = MOVING;
    for (var k = 0; k < nsub; k++) {
        let fo = f;
        let qo = q;
        let s = substep(i, f, q, v, h, m, a);
        f = s.f;
        q = s.q;
        v = s.v;
        drive = s.drive;
        event = s.event;
        if (event == LEFT) { return; }
        if (event == PINNED_AT_REST) { break; }
        let x0 = point_on_face(fo, face_bary(fo, qo));
        path = path + length(point_on_face(f, face_bary(f, q)) - x0);
        fast = max(fast, length(v));
        if (event == STOPPED) { break; }
    }
    set_si(i, 1u, f);
    slots[24u * i + 4u] = q.x;
    slots[24u * i + 5u] = q.y;
    set_sv3(i, 6u, v);
    set_sv3(i, 9u, drive);
    set_sv3(i, 12u, point_on_face(f, face_bary(f, q)));
    if (event == PINNED_AT_REST) {
        set_si(i, 2u, si(i, 2u) | PINNED);
        if (p.sleep == 1 && was_pinned && nsub == 1) {
            set_si(i, 2u, si(i, 2u) | SLEEP);
            set_si(i, 3u, bitcast<i32>(bodies[40 * b + 12]));
        }
    } else {
        set_si(i, 2u, si(i, 2u) & ~PINNED);
    }
    if (p.trail_count > 0 && fast > p.trail_speed && m > p.trail_min_mass && length(v) > 0.0) {
        var acc = slots[24u * i + 17u] + path;
        if (acc >= p.trail_spacing * a) {
            acc = 0.0;
            let back = -normalize(v);
            outs[o + 1u] = f32(p.trail_count);
            outs[o + 2u] = bitcast<f32>(f);
            outs[o + 3u] = q.x;
            outs[o + 4u] = q.y;
            outs[o + 5u] = back.x;
            outs[o + 6u] = back.y;
            outs[o + 7u] = back.z;
        }
        slots[24u * i + 17u] = acc;
    } else {
        slots[24u * i + 17u] = 0.0;
    }
}
