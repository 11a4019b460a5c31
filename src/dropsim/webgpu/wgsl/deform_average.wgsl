// A deforming body's update, pass 4 of 5 (physics/surface_update.py's tensor_average_pass):
// per corner of the body, the faces' tensors about its vertex (those within the crease angle
// of its own face), weighted by their areas. One invocation a corner.
//
//   fixed, csr, scratch: lib_deform.wgsl's; faces: read; S: pass 3's (a face); Sc: 9 words a
//   corner, written

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> fixed: array<f32>;
@group(0) @binding(2) var<storage, read> csr: array<f32>;
@group(0) @binding(3) var<storage, read> faces: array<f32>;
@group(0) @binding(4) var<storage, read> scratch: array<f32>;
@group(0) @binding(5) var<storage, read> S: array<f32>;
@group(0) @binding(6) var<storage, read_write> Sc: array<f32>;

//! include lib_deform.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.y * 65535u * 64u + gid.x;
    if (i >= u.n) { return; }
    let f = i / 3u;
    let v = u32(bitcast<i32>(fixed[8u * f + i % 3u]));
    let nf = face_normal(u.fo + f);
    var acc: array<f32, 9>;
    for (var q = 0u; q < 9u; q++) { acc[q] = 0.0; }
    var ws = 0.0;
    let k1 = u32(bitcast<i32>(csr[v + 1u]));
    for (var k = u32(bitcast<i32>(csr[v])); k < k1; k++) {
        let fj = u32(bitcast<i32>(csr[u.n_verts + 1u + k])) / 3u;
        if (dot(nf, face_normal(u.fo + fj)) >= u.cos_crease - 1.0e-6) {
            let a = scratch[4u * fj];
            for (var q = 0u; q < 9u; q++) { acc[q] = acc[q] + S[9u * fj + q] * a; }
            ws = ws + a;
        }
    }
    let inv = max(ws, 1.0e-30);
    for (var q = 0u; q < 9u; q++) { Sc[9u * i + q] = acc[q] / inv; }
}
