// The least distance of two droplets over the time since the last search (coalesce.py's
// swept_distance; included by the coalescence programs with `//! include lib_sweep.wgsl`).

// min over tau in [-T, 0] of |dx + tau dv|
fn swept_distance(dx: vec3<f32>, dv: vec3<f32>, T: f32) -> f32 {
    let vv = dot(dv, dv);
    var tau = 0.0;
    if (T > 0.0 && vv > 0.0) { tau = clamp(-dot(dx, dv) / vv, -T, 0.0); }
    return length(dx + tau * dv);
}
