// A deforming body's update, pass 1 of 5 (physics/surface_update.py's face_pass and
// motion_pass): per face of the body, its corners' positions, unit normal, Jacobian
// J = E T^-1, tangent frame (T along dP/du, B along dP/dv made orthogonal), (J^T J)^-1 J^T
// (zero where J^T J is singular), its corners' angles and its area; its corners' velocity
// and acceleration. One invocation a face. The rows written are the surface tables'
// (surface.wgsl's layouts), from the body's offset.
//
//   points: 3 vec4 a vertex (object space): position, velocity, acceleration (w unused)
//   corners, faces, motion: surface.wgsl's tables, written; scratch: written

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> fixed: array<f32>;
@group(0) @binding(3) var<storage, read_write> corners: array<f32>;
@group(0) @binding(4) var<storage, read_write> faces: array<f32>;
@group(0) @binding(5) var<storage, read_write> motion: array<f32>;
@group(0) @binding(6) var<storage, read_write> scratch: array<f32>;

//! include lib_deform.wgsl

fn fixed_vertex(f: u32, c: u32) -> u32 { return u32(bitcast<i32>(fixed[8u * f + c])); }
fn X(v: u32) -> vec3<f32> { return points[3u * v].xyz; }

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = gid.y * 65535u * 64u + gid.x;
    if (f >= u.n) { return; }
    let g = u.fo + f;
    var p: array<vec3<f32>, 3>;
    for (var c = 0u; c < 3u; c++) {
        let v = fixed_vertex(f, c);
        p[c] = X(v);
        let k = 8u * (3u * g + c);
        corners[k] = p[c].x; corners[k + 1u] = p[c].y; corners[k + 2u] = p[c].z;
        let vel = points[3u * v + 1u].xyz;
        let acc = points[3u * v + 2u].xyz;
        motion[k] = vel.x; motion[k + 1u] = vel.y; motion[k + 2u] = vel.z; motion[k + 3u] = 0.0;
        motion[k + 4u] = acc.x; motion[k + 5u] = acc.y; motion[k + 6u] = acc.z;
        motion[k + 7u] = 0.0;
    }
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let cr = cross(e1, e2);
    let a2 = length(cr);
    let n = cr / max(a2, 1.0e-30);
    let o = 36u * g;
    faces[o] = n.x; faces[o + 1u] = n.y; faces[o + 2u] = n.z;
    scratch[4u * f] = 0.5 * a2;
    let ti = 8u * f + 4u;
    let t00 = fixed[ti];
    let t01 = fixed[ti + 1u];
    let t10 = fixed[ti + 2u];
    let t11 = fixed[ti + 3u];
    let ju = e1 * t00 + e2 * t10;
    let jv = e1 * t01 + e2 * t11;
    faces[o + 13u] = ju.x; faces[o + 14u] = jv.x;
    faces[o + 15u] = ju.y; faces[o + 16u] = jv.y;
    faces[o + 17u] = ju.z; faces[o + 18u] = jv.z;
    var T = ju - dot(ju, n) * n;
    T = T / max(length(T), 1.0e-30);
    var B = jv - dot(jv, n) * n - dot(jv, T) * T;
    B = B / max(length(B), 1.0e-30);
    faces[o + 3u] = T.x; faces[o + 4u] = T.y; faces[o + 5u] = T.z;
    faces[o + 6u] = B.x; faces[o + 7u] = B.y; faces[o + 8u] = B.z;
    let a = dot(ju, ju);
    let b = dot(ju, jv);
    let d = dot(jv, jv);
    let det = a * d - b * b;
    var r0 = vec3<f32>(0.0);
    var r1 = vec3<f32>(0.0);
    if (abs(det) > 1.0e-30) {
        r0 = (ju * d - jv * b) / det;
        r1 = (jv * a - ju * b) / det;
    }
    faces[o + 19u] = r0.x; faces[o + 20u] = r0.y; faces[o + 21u] = r0.z;
    faces[o + 22u] = r1.x; faces[o + 23u] = r1.y; faces[o + 24u] = r1.z;
    for (var k = 0u; k < 3u; k++) {
        let qa = p[(k + 1u) % 3u] - p[k];
        let qb = p[(k + 2u) % 3u] - p[k];
        let cs = dot(qa, qb) / max(length(qa) * length(qb), 1.0e-30);
        scratch[4u * f + 1u + k] = acos(clamp(cs, -1.0, 1.0));
    }
}
