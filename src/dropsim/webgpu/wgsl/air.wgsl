// The air step (physics/air.py): gravity with buoyancy and the drag law (Clift and Gauvin's
// sphere, or the raindrop law: the oblate drop of Beard and Chuang, C_d fitted to Gunn and
// Kinzer), Velocity-Verlet, and the landing ray cast of the step's path relative to each
// body (x at its pose now, x1 at its pose after dt) against its BVH in its object space (bvh.py's flattened trees, two-sided triangles, the
// nearest hit). One invocation a slot.
//
// drops: 12 words a slot, read and written: x (3), mass (kg), v (3), phase (i32 bits),
//        a (3), age (s). A landed drop is left at its hit point with its velocity there
//        (less a deforming surface's own velocity at the hit, world axes: what the pool's
//        attach then takes as relative to the body's frame is relative to the surface).
// bodies: 24 words a body: world-from-object rotation (9, row-major), translation (3),
//        linear velocity (3), angular velocity (3, world), face offset, node offset,
//        triangle offset (i32 bits), and a deforming body's fastest vertex (m/s; 0: rigid).
// motion: surface.wgsl's (8 words a corner: the surface's own velocity, object frame), read
//        for a deforming body: the path is cast less the surface's own motion at the point
//        of the body nearest the drop (the Warp kernel's mesh_query_point), so that a moving
//        surface cannot pass through a drop (exact where the surface moves as one, first
//        order elsewhere).
// hits:  8 words a slot, written: status (0 flying, 1 landed, 2 lost: below the kill plane
//        or out of bounds), body, global face (i32 bits), barycentric weights of the face's
//        corners 0 and 1, the fraction of the step at the hit, 0, 0.
// What a landing or a loss does to the pool (attach, free the slot, count the mass) is the
// pool's business (the Warp engine's convert.attach and free_slot).

struct P {
    dt: f32, rho: f32, rho_air: f32, mu_air: f32,
    gx: f32, gy: f32, gz: f32, wx: f32,
    wy: f32, wz: f32, drag_law: i32, kill_y: f32,
    lox: f32, loy: f32, loz: f32, hix: f32,
    hiy: f32, hiz: f32, n_bodies: i32, n: u32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> drops: array<f32>;
@group(0) @binding(2) var<storage, read> bodies: array<f32>;
@group(0) @binding(3) var<storage, read> nodes: array<f32>;
@group(0) @binding(4) var<storage, read> tris: array<f32>;
@group(0) @binding(5) var<storage, read_write> hits: array<f32>;
@group(0) @binding(6) var<storage, read> motion: array<f32>;

//! include lib_motion.wgsl

const AIR: i32 = 2;
const EDGE: f32 = 1.0e-6;
const DRAG_RAINDROP: i32 = 0;
const DRAG_NONE: i32 = 2;
const PI: f32 = 3.141592653589793;
const MOBILE: f32 = 0.94;
const BLUNT: f32 = 1.25;

fn drag_force(v_rel: vec3<f32>, m: f32) -> vec3<f32> {
    let s = length(v_rel);
    if (s <= 0.0 || p.drag_law == DRAG_NONE) { return vec3<f32>(0.0); }
    let D = pow(6.0 * m / (PI * p.rho), 1.0 / 3.0);
    let Re = p.rho_air * s * D / p.mu_air;
    var cd = 24.0 / Re * (1.0 + 0.15 * pow(Re, 0.687)) + 0.42 / (1.0 + 42500.0 * pow(Re, -1.16));
    var area = 0.25 * PI * D * D;
    if (p.drag_law == DRAG_RAINDROP) {
        let d = D * 100.0;                                       // cm
        let ar = clamp(1.0048 + 0.0057 * d - 2.628 * d * d + 3.682 * d * d * d
                       - 1.677 * d * d * d * d, 0.3, 1.0);
        area = area * pow(ar, -2.0 / 3.0);
        cd = cd * MOBILE * (1.0 + BLUNT * (1.0 - ar));
    }
    return -0.5 * p.rho_air * cd * area * s * v_rel;
}

fn accel(v: vec3<f32>, m: f32) -> vec3<f32> {
    let g = vec3<f32>(p.gx, p.gy, p.gz);
    return g * (1.0 - p.rho_air / p.rho) + drag_force(v - vec3<f32>(p.wx, p.wy, p.wz), m) / m;
}

fn v3(buf_at: u32) -> vec3<f32> {
    return vec3<f32>(bodies[buf_at], bodies[buf_at + 1u], bodies[buf_at + 2u]);
}

// R^T w for body b's rotation
fn to_object(b: u32, w: vec3<f32>) -> vec3<f32> {
    let r = 24u * b;
    return vec3<f32>(bodies[r] * w.x + bodies[r + 3u] * w.y + bodies[r + 6u] * w.z,
                     bodies[r + 1u] * w.x + bodies[r + 4u] * w.y + bodies[r + 7u] * w.z,
                     bodies[r + 2u] * w.x + bodies[r + 5u] * w.y + bodies[r + 8u] * w.z);
}

struct Hit { t: f32, face: i32, u: f32, v: f32 }

fn box_hit(k: i32, o: vec3<f32>, inv: vec3<f32>, tmax: f32) -> bool {
    let b = 8 * k;
    let lo = vec3<f32>(nodes[b], nodes[b + 1], nodes[b + 2]);
    let hi = vec3<f32>(nodes[b + 4], nodes[b + 5], nodes[b + 6]);
    let t0 = (lo - o) * inv;
    let t1 = (hi - o) * inv;
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    let enter = max(max(tn.x, tn.y), max(tn.z, 0.0));
    let leave = min(min(tf.x, tf.y), min(tf.z, tmax));
    return enter <= leave;
}

// the nearest hit within tmax of the ray o + t d (d of unit length) on a body's tree
fn ray_cast(root: i32, tri0: i32, o: vec3<f32>, d: vec3<f32>, tmax: f32) -> Hit {
    var best = Hit(tmax, -1, 0.0, 0.0);
    var inv = vec3<f32>(1.0e30);
    for (var c = 0; c < 3; c++) {
        if (d[c] != 0.0) { inv[c] = 1.0 / d[c]; }
    }
    var stack: array<i32, 64>;
    var sp = 1;
    stack[0] = root;
    while (sp > 0) {
        sp--;
        let k = stack[sp];
        if (!box_hit(k, o, inv, best.t)) { continue; }
        let a = bitcast<i32>(nodes[8 * k + 3]);
        let count = bitcast<i32>(nodes[8 * k + 7]);
        if (count == 0) {
            if (sp < 62) {
                stack[sp] = root + a;
                stack[sp + 1] = root + a + 1;
                sp += 2;
            }
            continue;
        }
        for (var q = 0; q < count; q++) {
            let t = 12 * (tri0 + a + q);
            let v0 = vec3<f32>(tris[t], tris[t + 1], tris[t + 2]);
            let e1 = vec3<f32>(tris[t + 4], tris[t + 5], tris[t + 6]) - v0;
            let e2 = vec3<f32>(tris[t + 8], tris[t + 9], tris[t + 10]) - v0;
            let pv = cross(d, e2);
            let det = dot(e1, pv);
            if (det == 0.0) { continue; }                            // (two-sided)
            let id = 1.0 / det;
            let tv = o - v0;
            let b1 = dot(tv, pv) * id;
            // (the edges widened by EDGE: a ray along an edge two triangles share rounds
            // out of both in float32 and would slip between them)
            if (b1 < -EDGE || b1 > 1.0 + EDGE) { continue; }
            let qv = cross(tv, e1);
            let b2 = dot(d, qv) * id;
            if (b2 < -EDGE || b1 + b2 > 1.0 + EDGE) { continue; }
            let th = dot(e2, qv) * id;
            if (th >= 0.0 && th <= best.t) {
                best = Hit(th, bitcast<i32>(tris[t + 3]), 1.0 - b1 - b2, b1);
            }
        }
    }
    return best;
}

// the squared distance from p to the box of node k
fn box_dist2(k: i32, q: vec3<f32>) -> f32 {
    let b = 8 * k;
    let lo = vec3<f32>(nodes[b], nodes[b + 1], nodes[b + 2]);
    let hi = vec3<f32>(nodes[b + 4], nodes[b + 5], nodes[b + 6]);
    let d = max(max(lo - q, q - hi), vec3<f32>(0.0));
    return dot(d, d);
}

// the barycentric weights of the point of triangle (a, b, c) nearest q (Ericson, Real-Time
// Collision Detection 5.1.5)
fn nearest_weights(q: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec3<f32> {
    let ab = b - a;
    let ac = c - a;
    let ap = q - a;
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) { return vec3<f32>(1.0, 0.0, 0.0); }
    let bp = q - b;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) { return vec3<f32>(0.0, 1.0, 0.0); }
    let vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        let t = d1 / (d1 - d3);
        return vec3<f32>(1.0 - t, t, 0.0);
    }
    let cp = q - c;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) { return vec3<f32>(0.0, 0.0, 1.0); }
    let vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        let t = d2 / (d2 - d6);
        return vec3<f32>(1.0 - t, 0.0, t);
    }
    let va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0) {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return vec3<f32>(0.0, 1.0 - t, t);
    }
    let den = 1.0 / (va + vb + vc);
    let v = vb * den;
    let w = vc * den;
    return vec3<f32>(1.0 - v - w, v, w);
}

// the surface's own velocity (object frame) at the point of a body's tree nearest q within
// reach (zero where none is that near)
fn surface_velocity(root: i32, tri0: i32, fo: i32, q: vec3<f32>, reach: f32) -> vec3<f32> {
    var best = reach * reach;
    var vel = vec3<f32>(0.0);
    var stack: array<i32, 64>;
    var sp = 1;
    stack[0] = root;
    while (sp > 0) {
        sp--;
        let k = stack[sp];
        if (box_dist2(k, q) > best) { continue; }
        let a = bitcast<i32>(nodes[8 * k + 3]);
        let count = bitcast<i32>(nodes[8 * k + 7]);
        if (count == 0) {
            if (sp < 62) {
                stack[sp] = root + a;
                stack[sp + 1] = root + a + 1;
                sp += 2;
            }
            continue;
        }
        for (var j = 0; j < count; j++) {
            let t = 12 * (tri0 + a + j);
            let v0 = vec3<f32>(tris[t], tris[t + 1], tris[t + 2]);
            let v1 = vec3<f32>(tris[t + 4], tris[t + 5], tris[t + 6]);
            let v2 = vec3<f32>(tris[t + 8], tris[t + 9], tris[t + 10]);
            let w = nearest_weights(q, v0, v1, v2);
            let d = w.x * v0 + w.y * v1 + w.z * v2 - q;
            let d2 = dot(d, d);
            if (d2 <= best) {
                best = d2;
                vel = corner_motion(fo + bitcast<i32>(tris[t + 3]), w, 0u);
            }
        }
    }
    return vel;
}

// R w for body b's rotation (object to world)
fn to_world(b: u32, w: vec3<f32>) -> vec3<f32> {
    let r = 24u * b;
    return vec3<f32>(bodies[r] * w.x + bodies[r + 1u] * w.y + bodies[r + 2u] * w.z,
                     bodies[r + 3u] * w.x + bodies[r + 4u] * w.y + bodies[r + 5u] * w.z,
                     bodies[r + 6u] * w.x + bodies[r + 7u] * w.y + bodies[r + 8u] * w.z);
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 12u * i;
    let h = 8u * i;
    hits[h] = 0.0;
    if (bitcast<i32>(drops[s + 7u]) != AIR) { return; }
    let dt = p.dt;
    let x = vec3<f32>(drops[s], drops[s + 1u], drops[s + 2u]);
    let m = drops[s + 3u];
    let v = vec3<f32>(drops[s + 4u], drops[s + 5u], drops[s + 6u]);
    drops[s + 11u] = drops[s + 11u] + dt;
    let a0 = accel(v, m);
    let x1 = x + v * dt + 0.5 * a0 * (dt * dt);
    let a1 = accel(v + a0 * dt, m);
    let v1 = v + 0.5 * (a0 + a1) * dt;
    // the step's path relative to each body: x at its pose now to x1 at its pose after dt
    // (moved by its velocity, turned by its spin; first order in dt), in its object space
    var best = 2.0;
    var hb = -1;
    var hit = Hit(0.0, -1, 0.0, 0.0);
    var hseg = vec3<f32>(0.0);
    let seg = x1 - x;
    for (var b = 0; b < p.n_bodies; b++) {
        let r = 24u * u32(b);
        let T = v3(r + 9u);
        let o = to_object(u32(b), x - T);
        // the path relative to the body, in the world axes of its pose now
        var segw = seg - (v3(r + 12u) + cross(v3(r + 15u), x1 - T)) * dt;
        let fast = bodies[r + 21u];
        if (fast > 0.0) {          // (a deforming body: less its surface's own motion there)
            let vs = surface_velocity(bitcast<i32>(bodies[r + 19u]), bitcast<i32>(bodies[r + 20u]),
                                      bitcast<i32>(bodies[r + 18u]), o, length(segw) + fast * dt);
            segw = segw - to_world(u32(b), vs) * dt;
        }
        let L = length(segw);
        if (L > 0.0) {
            let q = ray_cast(bitcast<i32>(bodies[r + 19u]), bitcast<i32>(bodies[r + 20u]), o,
                             to_object(u32(b), segw / L), L);
            if (q.face >= 0) {
                let frac = q.t / L;
                if (frac < best) {
                    best = frac;
                    hb = b;
                    hit = q;
                    hseg = segw;
                }
            }
        }
    }
    if (hb >= 0) {
        let r = 24u * u32(hb);
        // the hit point in the world at the body's pose now (what the pool's attach takes)
        let xh = x + hseg * best;
        var vh = v + (a0 + (a1 - a0) * (0.5 * best)) * (best * dt);
        if (bodies[r + 21u] > 0.0) {
            let w = vec3<f32>(hit.u, hit.v, 1.0 - hit.u - hit.v);
            vh = vh - to_world(u32(hb), corner_motion(bitcast<i32>(bodies[r + 18u]) + hit.face,
                                                      w, 0u));
        }
        drops[s] = xh.x; drops[s + 1u] = xh.y; drops[s + 2u] = xh.z;
        drops[s + 4u] = vh.x; drops[s + 5u] = vh.y; drops[s + 6u] = vh.z;
        hits[h] = 1.0;
        hits[h + 1u] = bitcast<f32>(hb);
        hits[h + 2u] = bitcast<f32>(bitcast<i32>(bodies[r + 18u]) + hit.face);
        hits[h + 3u] = hit.u;
        hits[h + 4u] = hit.v;
        hits[h + 5u] = best;
        return;
    }
    var out = x1.y < p.kill_y;
    if (x1.x < p.lox || x1.x > p.hix || x1.y < p.loy || x1.y > p.hiy || x1.z < p.loz ||
        x1.z > p.hiz) {
        out = true;
    }
    if (out) {
        hits[h] = 2.0;
        return;
    }
    drops[s] = x1.x; drops[s + 1u] = x1.y; drops[s + 2u] = x1.z;
    drops[s + 4u] = v1.x; drops[s + 5u] = v1.y; drops[s + 6u] = v1.z;
    drops[s + 8u] = a1.x; drops[s + 9u] = a1.y; drops[s + 10u] = a1.z;
}
