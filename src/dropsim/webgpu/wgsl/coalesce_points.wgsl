// Coalescence, step 1 (physics/coalesce.py's grid_points): every surface droplet's point in
// its body's object space, its contact radius (in the point's 4th float) and its group (its
// body; -1 for a slot that is not a surface droplet), and the largest contact radius (an
// atomicMax on the bits of a non-negative float: exact). Slot layout as in surface.wgsl.

struct P { n: u32, radius_law: i32, paper_k: f32, rho: f32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> slots: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> bodies: array<f32>;
@group(0) @binding(4) var<storage, read_write> points: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> groups: array<i32>;
@group(0) @binding(6) var<storage, read_write> a_max: array<atomic<u32>>;

const SURFACE: i32 = 1;
//! include lib_shape.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    let x = vec3<f32>(slots[s + 12u], slots[s + 13u], slots[s + 14u]);
    if (bitcast<i32>(slots[s]) != SURFACE) {
        points[i] = vec4<f32>(x, 0.0);
        groups[i] = -1;
        return;
    }
    let f = bitcast<i32>(slots[s + 1u]);
    let b = bitcast<i32>(faces[36 * f + 25]);
    let m = slots[s + 15u];
    let a = shape_contact_radius(m, p.rho, bodies[40 * b + 15], bodies[40 * b + 16],
                                 p.radius_law, p.paper_k);
    points[i] = vec4<f32>(x, a);
    groups[i] = b;
    atomicMax(&a_max[0], bitcast<u32>(max(a, 0.0)));
}
