// A deforming body's update, pass 2 of 5 (physics/surface_update.py's corner_normal_pass):
// per corner of the body, the crease-aware vertex normal, the faces about its vertex whose
// normals are within the crease angle of its own face's weighted by their corners' angles
// there (its face's normal where they cancel). One invocation a corner.
//
//   fixed, csr, scratch: lib_deform.wgsl's; faces: read (the normals of pass 1); corners:
//   written (the normal, words 5..7)

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> fixed: array<f32>;
@group(0) @binding(2) var<storage, read> csr: array<f32>;
@group(0) @binding(3) var<storage, read> faces: array<f32>;
@group(0) @binding(4) var<storage, read> scratch: array<f32>;
@group(0) @binding(5) var<storage, read_write> corners: array<f32>;

//! include lib_deform.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.y * 65535u * 64u + gid.x;
    if (i >= u.n) { return; }
    let f = i / 3u;
    let v = u32(bitcast<i32>(fixed[8u * f + i % 3u]));
    let nf = face_normal(u.fo + f);
    var acc = vec3<f32>(0.0);
    let k1 = u32(bitcast<i32>(csr[v + 1u]));
    for (var k = u32(bitcast<i32>(csr[v])); k < k1; k++) {
        let j = u32(bitcast<i32>(csr[u.n_verts + 1u + k]));
        let nj = face_normal(u.fo + j / 3u);
        if (dot(nf, nj) >= u.cos_crease - 1.0e-6) {
            acc = acc + nj * scratch[4u * (j / 3u) + 1u + j % 3u];
        }
    }
    let L = length(acc);
    if (L < 1.0e-12) { acc = nf; } else { acc = acc / L; }
    let o = 8u * (3u * u.fo + i) + 5u;
    corners[o] = acc.x; corners[o + 1u] = acc.y; corners[o + 2u] = acc.z;
}
