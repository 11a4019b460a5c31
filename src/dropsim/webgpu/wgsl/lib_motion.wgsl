// A deforming surface's own motion at a point (included by the programs that read
// surface.wgsl's `motion` table, which each declares; not a program itself): 8 words a
// corner (3 a face of the surface tables): its velocity (3), 0, its acceleration (3), 0,
// object frame.

// the velocity (o = 0) or acceleration (o = 4) at barycentric weights l of (global) face f
fn corner_motion(f: i32, l: vec3<f32>, o: u32) -> vec3<f32> {
    var r = vec3<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        let c = 8u * (3u * u32(f) + k) + o;
        r = r + l[k] * vec3<f32>(motion[c], motion[c + 1u], motion[c + 2u]);
    }
    return r;
}
