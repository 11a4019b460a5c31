// The wet strokes (maps/splat.py: find_changes and sweep_strokes): a surface droplet that is
// the same droplet (id) as at the last paint, still on the same island, and moved, wets the
// band from its old to its new centre as wide as its contact disc, blurred at its edges: every
// texel of its island within reach of the segment takes the larger of its wetness and the
// stroke's (a band of half-width r blurred by a Gaussian of sigma STROKE_SOFT: erf from the
// same table as the Warp engine). Wetness is >= 0, so atomicMax on the f32 bits is an exact
// max. Layouts as in splat.wgsl; `prev` is the drops buffer of the last paint.

struct P {
    res: i32, n_faces: i32, face_offset: i32, n_slots: i32,
    rho: f32, cap_factor: f32, sin_theta: f32, cos_theta: f32,
    radius_law: i32, paper_k: f32, surface: i32, _a: i32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> texel: array<i32>;
@group(0) @binding(2) var<storage, read> face: array<f32>;
@group(0) @binding(3) var<storage, read> drops: array<f32>;
@group(0) @binding(4) var<storage, read> prev: array<f32>;
@group(0) @binding(5) var<storage, read> erf_table: array<f32>;
@group(0) @binding(6) var<storage, read_write> wet: array<atomic<u32>>;

//! include lib_shape.wgsl
const STROKE_PEAK: f32 = 0.85;
const STROKE_SOFT: f32 = 1.0;
const ERF_TOP: f32 = 4.0;
const ERF_STEPS: f32 = 2048.0;

fn contact_radius(m: f32) -> f32 {
    return shape_contact_radius(m, p.rho, p.cap_factor, p.sin_theta, p.radius_law, p.paper_k);
}

fn finite(x: f32) -> bool { return abs(x) <= 3.4028234e38; }

fn erf_lookup(x: f32) -> f32 {
    let a = abs(x);
    if (a >= ERF_TOP) { return sign(x); }
    let u = a * (ERF_STEPS / ERF_TOP);
    let k = i32(u);
    let f = u - f32(k);
    let e = erf_table[k] + f * (erf_table[k + 1] - erf_table[k]);
    if (x < 0.0) { return -e; }
    return e;
}

fn stroke_wetness(d: f32, r: f32) -> f32 {
    let rr = max(r, 0.5);
    let s = 1.0 / (1.4142135623730951 * STROKE_SOFT);
    let a = (rr - d) * s;
    let b = (rr + d) * s;
    if (a > ERF_TOP) { return STROKE_PEAK; }
    return STROKE_PEAK * 0.5 * (erf_lookup(a) + erf_lookup(b));
}

// the body-local face of a slot drawn on this body, -1 when it is not
fn on_face(buf_phase: f32, buf_face: f32) -> i32 {
    if (bitcast<i32>(buf_phase) != p.surface) { return -1; }
    let f = bitcast<i32>(buf_face) - p.face_offset;
    if (f < 0 || f >= p.n_faces) { return -1; }
    return f;
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let k = i32(g.y * 65535u * 64u + g.x);
    if (k >= p.n_slots) { return; }
    let f = on_face(drops[8 * k], drops[8 * k + 1]);
    let f0 = on_face(prev[8 * k], prev[8 * k + 1]);
    if (f < 0 || f0 < 0) { return; }
    if (bitcast<i32>(drops[8 * k + 2]) != bitcast<i32>(prev[8 * k + 2])) { return; }
    let isl = bitcast<i32>(face[8 * f + 6]);
    if (bitcast<i32>(face[8 * f0 + 6]) != isl) { return; }
    let c0 = vec2<f32>(drops[8 * k + 3], drops[8 * k + 4]);
    let o = vec2<f32>(prev[8 * k + 3], prev[8 * k + 4]);
    if (!(length(c0 - o) > 0.0)) { return; }
    let ju = vec3<f32>(face[8 * f], face[8 * f + 2], face[8 * f + 4]);
    let jv = vec3<f32>(face[8 * f + 1], face[8 * f + 3], face[8 * f + 5]);
    let scale = sqrt(max(length(cross(ju, jv)), 1.0e-30));          // m per uv
    let r_uv = contact_radius(drops[8 * k + 5]) / scale;
    let R = f32(p.res);
    let p0 = vec2<f32>(o.x * R - 0.5, o.y * R - 0.5);
    let p1 = vec2<f32>(c0.x * R - 0.5, c0.y * R - 0.5);
    let r = r_uv * R;
    let seg = p1 - p0;
    let L2 = dot(seg, seg);
    if (!(finite(r) && finite(L2)) || r <= 0.0 || L2 > (0.25 * R) * (0.25 * R)) {
        return;                                                      // (a jump, not a slide)
    }
    let reach = max(r, 0.5) + 3.0 * STROKE_SOFT;
    let i0 = max(i32(floor(min(p0.x, p1.x) - reach)), 0);
    let i1 = min(i32(ceil(max(p0.x, p1.x) + reach)) + 1, p.res);
    let j0 = max(i32(floor(min(p0.y, p1.y) - reach)), 0);
    let j1 = min(i32(ceil(max(p0.y, p1.y) + reach)) + 1, p.res);
    for (var j = j0; j < j1; j++) {
        for (var i = i0; i < i1; i++) {
            let t = j * p.res + i;
            if (texel[t] != isl) { continue; }
            if (bitcast<f32>(atomicLoad(&wet[t])) >= STROKE_PEAK) { continue; }
            let q = vec2<f32>(f32(i), f32(j)) - p0;
            var s = 0.0;
            if (L2 > 0.0) { s = clamp(dot(q, seg) / L2, 0.0, 1.0); }
            let d = length(q - seg * s);
            if (d < reach) {
                atomicMax(&wet[t], bitcast<u32>(max(stroke_wetness(d, r), 0.0)));
            }
        }
    }
}
