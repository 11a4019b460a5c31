// The surface model as the surface step, coalescence and the trails read it (included by
// their programs with `//! include lib_surface.wgsl`; not a program itself): the corner, face
// and border half-edge tables, points, normals, curvature on faces, parallel transport, and
// the walk that follows a tangent step across edges (the hinge rotation) and seams (the twin
// point; the half-edge's rotation, or the paper's eq. 24). The including program declares
// `corners`, `faces` and `hes` (layouts in surface.wgsl).

const SEAM_CARRY: i32 = 0;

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

fn walk(f0: i32, p0: vec2<f32>, d0: vec3<f32>, v0: vec3<f32>, u0: vec3<f32>, seam_mode: i32,
        max_walk: i32) -> Walk {
    var f = f0;
    var q = p0;
    var d = d0;
    var v = v0;
    var u = u0;
    var status = 2;
    var entry = -1;
    for (var it = 0; it < max_walk; it++) {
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
            if (seam_mode == SEAM_CARRY) {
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

