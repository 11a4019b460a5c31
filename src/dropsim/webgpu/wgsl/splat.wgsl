// The splat (maps/splat.py, paper 3.6): every surface droplet of one body drawn into its
// atlas as its profile over its contact disc, the footprint measured in metres through the
// face's Jacobian J (so a droplet on a stretched island is round on the model), the parts
// beyond its island's border drawn around its centre carried across the seam (eq. 25).
// Overlaps keep the higher surface. A sliding drop's footprint is stretched along its
// velocity (maps/splat.py's footprint_axes: two half-ellipses on its direction, the tail
// longer, the round footprint's area) where `stretch` (MapParams.elongation - 1) is not 0.
//
// WGSL has no float atomics. Heights and coverage are >= 0, and for floats >= 0 the order
// of their bit patterns as u32 is the order of their values, so atomicMax on the bits is an
// exact float max (no rounding, no error bound); a value that rounds below zero is drawn as
// zero, which a max with the cleared image gives anyway.
//
// Layouts (all 32-bit words, ints stored as their bits where a buffer mixes them):
//   texel: island (plane 0) and jump_edge (plane 1), res * res each
//   face:  8 words a face: J row-major (J00 J01 J10 J11 J20 J21), island (i32 bits), 0
//   he:    16 words a half-edge: face, island, twin (i32 bits), uv a, uv b, twin uv a,
//          twin uv b, map row-major (m00 m01 m10 m11), 0
//   drops: 8 words a slot: phase, face, id (i32 bits), u, v, mass (kg), and its velocity in
//          the face's uv (du/dt, dv/dt: J times it is its velocity along the surface)
//   out:   coverage (plane 0) and height (plane 1) as f32 bits

struct P {
    res: i32, n_faces: i32, face_offset: i32, n_slots: i32,
    rho: f32, cap_factor: f32, sin_theta: f32, cos_theta: f32,
    radius_law: i32, paper_k: f32, profile: i32, surface: i32,
    stretch: f32, ca_speed: f32, _a: u32, _b: u32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> texel: array<i32>;
@group(0) @binding(2) var<storage, read> face: array<f32>;
@group(0) @binding(3) var<storage, read> he: array<f32>;
@group(0) @binding(4) var<storage, read> drops: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<atomic<u32>>;

//! include lib_shape.wgsl
const PROFILE_PAPER: i32 = 1;
const TAIL: f32 = 0.5;      // (maps/splat.py's TAIL: the tail's share of the stretch)

// (front, rear, across) of a footprint sliding at `speed` (maps/splat.py's footprint_axes)
fn footprint_axes(speed: f32) -> vec3<f32> {
    var A = 1.0;
    if (p.ca_speed > 0.0) { A = 1.0 + p.stretch * min(speed / p.ca_speed, 1.0); }
    let sc = sqrt(A);
    let k = TAIL * (sc - 1.0) / sc;
    return vec3<f32>(sc * (1.0 - k), sc * (1.0 + k), sc);
}

fn contact_radius(m: f32) -> f32 {
    return shape_contact_radius(m, p.rho, p.cap_factor, p.sin_theta, p.radius_law, p.paper_k);
}

fn ju_of(f: i32) -> vec3<f32> {
    return vec3<f32>(face[8 * f], face[8 * f + 2], face[8 * f + 4]);
}

fn jv_of(f: i32) -> vec3<f32> {
    return vec3<f32>(face[8 * f + 1], face[8 * f + 3], face[8 * f + 5]);
}

fn face_island(f: i32) -> i32 { return bitcast<i32>(face[8 * f + 6]); }
fn he_i(h: i32, k: i32) -> i32 { return bitcast<i32>(he[16 * h + k]); }
fn he_v(h: i32, k: i32) -> vec2<f32> { return vec2<f32>(he[16 * h + k], he[16 * h + k + 1]); }
fn island_at(j: i32, i: i32) -> i32 { return texel[j * p.res + i]; }
fn jump_edge_at(j: i32, i: i32) -> i32 { return texel[p.res * p.res + j * p.res + i]; }

// (i0, i1, j0, j1) texel window of a disc of metric radius a at uv c (i1 < i0: none)
fn disc_box(c: vec2<f32>, ju: vec3<f32>, jv: vec3<f32>, a: f32) -> vec4<i32> {
    let g00 = dot(ju, ju);
    let g01 = dot(ju, jv);
    let g11 = dot(jv, jv);
    let tr = g00 + g11;
    let det = g00 * g11 - g01 * g01;
    let lam = 0.5 * tr - sqrt(max(0.25 * tr * tr - det, 0.0));
    if (lam <= 0.0) { return vec4<i32>(0, -1, 0, -1); }
    let res = f32(p.res);
    let r_t = i32(ceil(a / sqrt(lam) * res)) + 1;
    let ci = i32(floor(c.x * res));
    let cj = i32(floor(c.y * res));
    return vec4<i32>(max(ci - r_t, 0), min(ci + r_t, p.res - 1), max(cj - r_t, 0),
                     min(cj + r_t, p.res - 1));
}

fn profile_at(d: f32, a: f32, Rs: f32, h0: f32) -> f32 {
    if (p.profile == PROFILE_PAPER) { return h0 * (1.0 - d / a); }
    return sqrt(max(Rs * Rs - d * d, 0.0)) - (Rs - h0);
}

// the footprint of contact radius a at uv c on face f's island; a sliding one's (axes not 1)
// stretched along its direction t (object space), its window reaching its longest semi-axis
fn draw(c: vec2<f32>, f: i32, a: f32, Rs: f32, h0: f32, t: vec3<f32>, axes: vec3<f32>) {
    let ju = ju_of(f);
    let jv = jv_of(f);
    let isl = face_island(f);
    let round = axes.z == 1.0;
    let box = disc_box(c, ju, jv, a * max(axes.y, 1.0));
    let res = f32(p.res);
    let nn = p.res * p.res;
    for (var j = box.z; j <= box.w; j++) {
        for (var i = box.x; i <= box.y; i++) {
            if (island_at(j, i) != isl) { continue; }
            let du = (f32(i) + 0.5) / res - c.x;
            let dv = (f32(j) + 0.5) / res - c.y;
            let o = ju * du + jv * dv;
            var d = length(o);
            if (!round) {
                let x = dot(o, t);
                let y2 = max(dot(o, o) - x * x, 0.0);
                var sx = axes.x;
                if (x < 0.0) { sx = axes.y; }
                d = sqrt((x / sx) * (x / sx) + y2 * axes.z * axes.z);
            }
            if (d < a) {
                let t = j * p.res + i;
                atomicMax(&out[nn + t], bitcast<u32>(max(profile_at(d, a, Rs, h0), 0.0)));
                atomicMax(&out[t], bitcast<u32>(1.0));
            }
        }
    }
}

// a border edge of island isl under the rim of the disc, not `skip` (-1: none)
fn seam_edge(c: vec2<f32>, ju: vec3<f32>, jv: vec3<f32>, a: f32, isl: i32, skip: i32) -> i32 {
    let res = f32(p.res);
    for (var k = 0; k < 12; k++) {
        let phi = f32(k) * 0.5235987755982988;
        let e = vec2<f32>(cos(phi), sin(phi));
        let L = length(ju * e.x + jv * e.y);
        if (L <= 0.0) { continue; }
        let q = c + e * (0.999 * a / L);
        let ti = clamp(i32(floor(q.x * res)), 0, p.res - 1);
        let tj = clamp(i32(floor(q.y * res)), 0, p.res - 1);
        if (island_at(tj, ti) == isl) { continue; }
        let h = jump_edge_at(tj, ti);
        if (h < 0) { continue; }
        if (he_i(h, 1) != isl || he_i(h, 2) < 0) { continue; }
        if (h == skip) { continue; }
        return h;
    }
    return -1;
}

// the disc centre c carried across border edge h onto the partner island (eq. 25)
fn across(h: i32, c: vec2<f32>) -> vec2<f32> {
    let ua = he_v(h, 3);
    let ub = he_v(h, 5);
    let ab = ub - ua;
    let t = clamp(dot(c - ua, ab) / dot(ab, ab), 0.0, 1.0);
    let Q = ua + t * ab;
    let ta = he_v(h, 7);
    let Q2 = ta + t * (he_v(h, 9) - ta);
    let x = c - Q;
    let m = 16 * h + 11;
    return Q2 + vec2<f32>(he[m] * x.x + he[m + 1] * x.y, he[m + 2] * x.x + he[m + 3] * x.y);
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = i32(g.y * 65535u * 64u + g.x);
    if (k >= p.n_slots) { return; }
    if (bitcast<i32>(drops[8 * k]) != p.surface) { return; }
    let f = bitcast<i32>(drops[8 * k + 1]) - p.face_offset;
    if (f < 0 || f >= p.n_faces) { return; }
    let c = vec2<f32>(drops[8 * k + 3], drops[8 * k + 4]);
    let a = contact_radius(drops[8 * k + 5]);
    let Rs = a / p.sin_theta;
    let h0 = Rs * (1.0 - p.cos_theta);
    let ju = ju_of(f);
    let jv = jv_of(f);
    var axes = vec3<f32>(1.0);
    var t = vec3<f32>(0.0);
    if (p.stretch > 0.0) {
        let v = ju * drops[8 * k + 6] + jv * drops[8 * k + 7];
        let sp = length(v);
        if (sp > 0.0) {
            axes = footprint_axes(sp);
            t = v / sp;
        }
    }
    draw(c, f, a, Rs, h0, t, axes);
    let isl = face_island(f);
    let reach = a * max(axes.y, 1.0);
    let e1 = seam_edge(c, ju, jv, reach, isl, -1);
    var e2 = -1;
    if (e1 >= 0) { e2 = seam_edge(c, ju, jv, reach, isl, e1); }
    for (var n = 0; n < 2; n++) {
        var h = e1;
        if (n == 1) { h = e2; }
        if (h < 0) { continue; }
        let c2 = across(h, c);
        let f2 = he_i(he_i(h, 2), 0);
        draw(c2, f2, a, Rs, h0, t, axes);
    }
}
