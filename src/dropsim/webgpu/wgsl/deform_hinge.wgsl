// A deforming body's update, its seams (physics/surface_update.py's hinge_pass): per border
// half-edge of the body, the rotation about its edge taking its face's normal to its twin's
// (Rodrigues; the identity where it has no twin): words 11..19 of its row (row-major). One
// invocation a border half-edge; after deform_faces.
//
//   points: deform_faces.wgsl's; hinge: 4 words a border half-edge: its edge's vertices a
//   and b, its face and its twin's face (the body's own numbers; -1: no twin); faces: read;
//   hes: written

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> hinge: array<i32>;
@group(0) @binding(3) var<storage, read> faces: array<f32>;
@group(0) @binding(4) var<storage, read_write> hes: array<f32>;

//! include lib_deform.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = gid.y * 65535u * 64u + gid.x;
    if (h >= u.n) { return; }
    var R = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0),
                        vec3<f32>(0.0, 0.0, 1.0));
    if (hinge[4u * h + 3u] >= 0) {
        let k = normalize(points[3u * u32(hinge[4u * h + 1u])].xyz -
                          points[3u * u32(hinge[4u * h])].xyz);
        let n0 = face_normal(u.fo + u32(hinge[4u * h + 2u]));
        let n1 = face_normal(u.fo + u32(hinge[4u * h + 3u]));
        let ang = atan2(dot(cross(n0, n1), k), dot(n0, n1));
        // (K: the cross-product matrix of k, as columns; R = I + sin K + (1 - cos) K K)
        let K = mat3x3<f32>(vec3<f32>(0.0, k.z, -k.y), vec3<f32>(-k.z, 0.0, k.x),
                            vec3<f32>(k.y, -k.x, 0.0));
        R = R + K * sin(ang) + (K * K) * (1.0 - cos(ang));
    }
    let o = 20u * (u.ho + h) + 11u;
    for (var i = 0u; i < 3u; i++) {
        for (var j = 0u; j < 3u; j++) { hes[o + 3u * i + j] = R[j][i]; }     // (row-major)
    }
}
