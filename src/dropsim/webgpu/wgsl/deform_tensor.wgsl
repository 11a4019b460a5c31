// A deforming body's update, pass 3 of 5 (physics/surface_update.py's tensor_pass): per face
// of the body, the second fundamental form fitted to the changes of its corners' normals
// along its edges (Rusinkiewicz 2004; least squares for e, f, g of II = [[e, f], [f, g]]),
// as a 3D tensor [T B] II [T B]^T. One invocation a face.
//
//   corners, faces: read (passes 1 and 2); S: 9 words a face, written

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read_write> S: array<f32>;

//! include lib_deform.wgsl

fn cpos(c: u32) -> vec3<f32> { return vec3<f32>(corners[8u * c], corners[8u * c + 1u], corners[8u * c + 2u]); }
fn cnrm(c: u32) -> vec3<f32> { return vec3<f32>(corners[8u * c + 5u], corners[8u * c + 6u], corners[8u * c + 7u]); }

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = gid.y * 65535u * 64u + gid.x;
    if (f >= u.n) { return; }
    let g = u.fo + f;
    let o = 36u * g;
    let T = vec3<f32>(faces[o + 3u], faces[o + 4u], faces[o + 5u]);
    let B = vec3<f32>(faces[o + 6u], faces[o + 7u], faces[o + 8u]);
    // (A symmetric: its rows (a00 a01 0), (a01 a11 a12), (0 a12 a22))
    var a00 = 0.0; var a01 = 0.0; var a11 = 0.0; var a12 = 0.0; var a22 = 0.0;
    var r = vec3<f32>(0.0);
    for (var c = 0u; c < 3u; c++) {
        let cb = 3u * g + (c + 2u) % 3u;
        let ca = 3u * g + (c + 1u) % 3u;
        let e = cpos(cb) - cpos(ca);
        let dn = cnrm(cb) - cnrm(ca);
        let x = dot(e, T);
        let y = dot(e, B);
        let uu = dot(dn, T);
        let w = dot(dn, B);
        a00 = a00 + x * x;
        a01 = a01 + x * y;
        a11 = a11 + (y * y + x * x);
        a12 = a12 + x * y;
        a22 = a22 + y * y;
        r = r + vec3<f32>(x * uu, y * uu + x * w, y * w);
    }
    let A = mat3x3<f32>(vec3<f32>(a00, a01, 0.0), vec3<f32>(a01, a11, a12),
                        vec3<f32>(0.0, a12, a22));              // (symmetric: rows = columns)
    let det = determinant(A);
    var efg = vec3<f32>(0.0);
    if (abs(det) > 1.0e-30) {
        // A^-1 r by the adjugate: A^-1's rows are the columns' cross products over det
        efg = vec3<f32>(dot(cross(A[1], A[2]), r), dot(cross(A[2], A[0]), r),
                        dot(cross(A[0], A[1]), r)) / det;
    }
    for (var i = 0u; i < 3u; i++) {
        for (var j = 0u; j < 3u; j++) {
            S[9u * f + 3u * i + j] = T[i] * T[j] * efg.x + (T[i] * B[j] + B[i] * T[j]) * efg.y +
                                     B[i] * B[j] * efg.z;
        }
    }
}
