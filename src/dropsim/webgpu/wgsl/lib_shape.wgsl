// The shape law (physics/shape.py's wp_contact_radius), included by the programs that size a
// droplet (`//! include lib_shape.wgsl`; not a program itself): the contact radius (m) of a
// droplet of mass m (kg), the spherical cap of the body's contact angle (V = cap_factor R^3,
// a = R sin theta) or the paper's eq. 26 (a = paper_k m).

const RADIUS_PAPER: i32 = 1;

fn shape_contact_radius(m: f32, rho: f32, cap_factor: f32, sin_theta: f32, radius_law: i32,
                        paper_k: f32) -> f32 {
    if (radius_law == RADIUS_PAPER) { return paper_k * m; }
    let vol = m / rho;
    return pow(vol / cap_factor, 1.0 / 3.0) * sin_theta;
}
