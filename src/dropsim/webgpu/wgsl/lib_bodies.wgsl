// The bodies' table as the surface step and the wipers read it (included by their programs with
// `//! include lib_bodies.wgsl`; not a program itself): 40 words a body (the layout is in
// surface.wgsl's header). The including program declares `bodies`.

fn bv3(b: i32, o: i32) -> vec3<f32> {
    let k = 40 * b + o;
    return vec3<f32>(bodies[k], bodies[k + 1], bodies[k + 2]);
}
fn bf(b: i32, o: i32) -> f32 { return bodies[40 * b + o]; }
fn rot_mul(b: i32, v: vec3<f32>) -> vec3<f32> {
    let k = 40 * b + 22;
    return vec3<f32>(bodies[k] * v.x + bodies[k + 1] * v.y + bodies[k + 2] * v.z,
                     bodies[k + 3] * v.x + bodies[k + 4] * v.y + bodies[k + 5] * v.z,
                     bodies[k + 6] * v.x + bodies[k + 7] * v.y + bodies[k + 8] * v.z);
}
