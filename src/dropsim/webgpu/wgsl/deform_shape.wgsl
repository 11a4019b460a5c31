// A deforming body's update, pass 5 of 5 (physics/surface_update.py's shape_pass): per face
// of the body, the mean of its corners' tensors in its own (T, B) basis: the shape operator
// II (words 9..12 of its row, row-major). One invocation a face.
//
//   Sc: pass 4's (9 words a corner); faces: T and B read, II written

@group(0) @binding(0) var<uniform> u: U;
@group(0) @binding(1) var<storage, read> Sc: array<f32>;
@group(0) @binding(2) var<storage, read_write> faces: array<f32>;

//! include lib_deform.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = gid.y * 65535u * 64u + gid.x;
    if (f >= u.n) { return; }
    let o = 36u * (u.fo + f);
    let T = vec3<f32>(faces[o + 3u], faces[o + 4u], faces[o + 5u]);
    let B = vec3<f32>(faces[o + 6u], faces[o + 7u], faces[o + 8u]);
    var MT = vec3<f32>(0.0);
    var MB = vec3<f32>(0.0);
    for (var i = 0u; i < 3u; i++) {
        var row = vec3<f32>(0.0);
        for (var j = 0u; j < 3u; j++) {
            row[j] = (Sc[9u * (3u * f) + 3u * i + j] + Sc[9u * (3u * f + 1u) + 3u * i + j] +
                      Sc[9u * (3u * f + 2u) + 3u * i + j]) / 3.0;
        }
        MT[i] = dot(row, T);
        MB[i] = dot(row, B);
    }
    faces[o + 9u] = dot(T, MT);
    faces[o + 10u] = dot(T, MB);
    faces[o + 11u] = dot(B, MT);
    faces[o + 12u] = dot(B, MB);
}
