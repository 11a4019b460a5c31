// The surface step (physics/surface.py, walk.py, forces.py, evaporate.py; docs/method.md,
// "The surface step"): one invocation a slot. Forces from gravity (with the body's own
// acceleration), the rotating frame's terms and the wind's drag on the cap; the normal force
// and detachment (with the air's lift: blow-off); pinning (static friction and Furmidge retention); the implicit update of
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
//           lin_vel (3), deforming (1.0: read motion), 0, 0 (object-frame vectors but rot,
//           trans, lin_vel)
//   motion:  8 a corner (3 a face), read only for a deforming body: the surface's own
//           velocity (3), 0, acceleration (3), 0 (object frame; dropsim.deform)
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
    n: u32, boundary_layer: f32, lift_ratio: f32, _c: u32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> hes: array<f32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read_write> slots: array<f32>;
@group(0) @binding(6) var<storage, read_write> outs: array<f32>;
@group(0) @binding(7) var<storage, read> motion: array<f32>;
// heated zones and flow textures: per body b, heat[5b] = 1 + where its heat texture starts
// in heat (as i32 bits; 0: none), heat[5b + 1] its texels a side (i32 bits), heat[5b + 2]
// its rate (kg/(m s) at 1), heat[5b + 3] = 1 + where its flow texture starts (3 floats a
// texel; 0: none), heat[5b + 4] its texels a side; the textures after, rows by v
// (physics/model.py's heat_at, flow_at); all zero: none anywhere
@group(0) @binding(8) var<storage, read> heat: array<f32>;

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
//! include lib_shape.wgsl
const PI: f32 = 3.141592653589793;

//! include lib_surface.wgsl

// ---------------------------------------------------------------- bodies
//! include lib_bodies.wgsl
//! include lib_motion.wgsl


// ---------------------------------------------------------------- the laws
fn contact_radius(m: f32, b: i32) -> f32 {
    return shape_contact_radius(m, p.rho, bf(b, 15), bf(b, 16), p.radius_law, p.paper_k);
}
fn wind_drag(a: f32, b: i32, n: vec3<f32>, wind: vec3<f32>, rel: vec3<f32>) -> vec3<f32> {
    if (dot(wind, n) > 0.0) { return vec3<f32>(0.0); }
    let th = bf(b, 18);
    let st = bf(b, 16);
    let ct = bf(b, 17);
    let Rr = a / st;
    let side = Rr * Rr * (th - st * ct);
    let top = PI * a * a;
    var rn = dot(rel, n);
    var rt = rel - rn * n;
    var speed = length(rel);
    if (p.boundary_layer > 0.0) {       // in the layer the air flows along the surface
        rt = rt * boundary_factor(a * (1.0 - ct) / st, p.boundary_layer);
        rn = 0.0;
        speed = length(rt);
    }
    return 0.5 * p.rho_air * p.cd * speed * (side * rt + top * rn * n);
}
// the tangential air a cap of height h feels in a boundary layer of thickness delta (the
// 1/7-power profile, u^2 averaged over the height: physics/forces.py, boundary_factor)
fn boundary_factor(h: f32, delta: f32) -> f32 {
    if (delta <= 0.0) { return 1.0; }
    let hh = max(h, 1.0e-30);
    if (hh <= delta) { return 0.8819171036881969 * pow(hh / delta, 1.0 / 7.0); }
    return sqrt(1.0 - 2.0 * delta / (9.0 * hh));
}
fn spin_accel(w: vec3<f32>, al: vec3<f32>, x: vec3<f32>) -> vec3<f32> {
    return -cross(w, cross(w, x)) - cross(al, x);
}
fn frame_accel(x: vec3<f32>, v: vec3<f32>, n: vec3<f32>, b: i32) -> vec3<f32> {
    let w = bv3(b, 6);
    let wt = w - dot(w, n) * n;
    return spin_accel(w, bv3(b, 9), x) - 2.0 * cross(wt, v);
}
// the air relative to the droplet: the surface point moves with the body (w x x) and with
// its own deformation (vs)
fn air_drag(x: vec3<f32>, v: vec3<f32>, a: f32, b: i32, n: vec3<f32>, vs: vec3<f32>,
            q: vec2<f32>) -> vec3<f32> {
    // (a flow texture: the air over the surface per unit free-stream speed; physics/surface.py)
    let t = flow_texel(b, q);
    if (t >= 0) {
        let u = length(bv3(b, 3) - cross(bv3(b, 6), x));
        let free = u * vec3<f32>(heat[t], heat[t + 1], heat[t + 2]) - vs;
        return wind_drag(a, b, n, free, free - v);
    }
    let free = bv3(b, 3) - vs;
    return wind_drag(a, b, n, free, free - cross(bv3(b, 6), x) - v);
}
// a deforming surface's own velocity (o = 0) or acceleration (o = 4) at barycentrics l of
// face f (zero on a rigid body)
fn surface_motion(f: i32, l: vec3<f32>, o: u32) -> vec3<f32> {
    if (bf(face_body(f), 37) == 0.0) { return vec3<f32>(0.0); }
    return corner_motion(f, l, o);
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
    set_sv3(i, 6u, rot_mul(b, v + vn * n + cross(bv3(b, 6), x) + surface_motion(f, l, 0u))
        + bv3(b, 34));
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
    let drag = air_drag(x, v, a, b, n, surface_motion(f, l, 0u), q);
    let fe = m * (bv3(b, 0) - surface_motion(f, l, 4u) + frame_accel(x, v, n, b)) + drag;
    let speed = length(v);
    var kn = 0.0;
    if (speed > 0.0) { kn = normal_curvature(f, v / speed); }
    // lift, a multiple of the tangential drag, off the surface (blow-off)
    let fN = -dot(fe, n) + bf(b, 21) * p.gamma * 2.0 * a - kn * m * speed * speed
        - p.lift_ratio * length(drag - dot(drag, n) * n);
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
    let wk = walk(f, q, transport(d, n, nf), transport(vnew, n, nf), vec3<f32>(0.0),
                  p.seam_mode, p.max_walk);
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

// the extra evaporation rate of a heated zone at uv q on body b (0: none): its texture's
// nearest texel times its rate (physics/model.py's heat_at)
fn heat_at(b: i32, q: vec2<f32>) -> f32 {
    let o = bitcast<i32>(heat[5 * b]) - 1;
    if (o < 0) { return 0.0; }
    let R = bitcast<i32>(heat[5 * b + 1]);
    let x = clamp(i32(q.x * f32(R)), 0, R - 1);
    let y = clamp(i32(q.y * f32(R)), 0, R - 1);
    return heat[5 * b + 2] * heat[o + y * R + x];
}

// where body b has a flow texture: the texel's start in heat (-1: none)
fn flow_texel(b: i32, q: vec2<f32>) -> i32 {
    let o = bitcast<i32>(heat[5 * b + 3]) - 1;
    if (o < 0) { return -1; }
    let R = bitcast<i32>(heat[5 * b + 4]);
    let x = clamp(i32(q.x * f32(R)), 0, R - 1);
    let y = clamp(i32(q.y * f32(R)), 0, R - 1);
    return o + 3 * (y * R + x);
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
    let k_ev = p.evaporation + heat_at(b, q);          // (a heated zone adds to it)
    if (k_ev > 0.0) {
        let m0 = slots[24u * i + 15u];
        let dm = k_ev * a * dt;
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
