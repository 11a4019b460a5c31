// Trails (physics/trails.py, paper 3.5): for each request (a fast droplet that has gone
// trail_spacing contact radii), the places of its 2^n - 1 trail droplets, evenly along that
// stretch of path behind its rear contact line (a + s j / 2^n behind its centre, walked back
// along the surface). One invocation a request; which slots the trail droplets take (the free
// stack, in request order) is the pool's business.
//   reqs:  12 words a request: slot, count, face (i32 bits), uv (2), back (3), the
//          droplet's mass (kg), 0, 0, 0
//   outs:  8 words a trail droplet (request r, droplet j at r * 64 + j): arrived (1) or not
//          (0), face (i32 bits), uv (2), position (3), 0

struct P {
    n_req: u32, seam_mode: i32, max_walk: i32, radius_law: i32,
    paper_k: f32, rho: f32, trail_spacing: f32, _a: f32,
}

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> corners: array<f32>;
@group(0) @binding(2) var<storage, read> faces: array<f32>;
@group(0) @binding(3) var<storage, read> hes: array<f32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read> reqs: array<f32>;
@group(0) @binding(6) var<storage, read_write> outs: array<f32>;

//! include lib_shape.wgsl

//! include lib_surface.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let r = g.y * 65535u * 64u + g.x;
    if (r >= p.n_req) { return; }
    let q = 12u * r;
    let k = bitcast<i32>(reqs[q + 1u]);
    let f0 = bitcast<i32>(reqs[q + 2u]);
    let p0 = vec2<f32>(reqs[q + 3u], reqs[q + 4u]);
    let back = vec3<f32>(reqs[q + 5u], reqs[q + 6u], reqs[q + 7u]);
    let b = face_body(f0);
    let m = reqs[q + 8u];
    let a = shape_contact_radius(m, p.rho, bodies[40 * b + 15], bodies[40 * b + 16],
                                 p.radius_law, p.paper_k);
    let span = p.trail_spacing * a;
    for (var j = 0; j < k; j++) {
        let o = 8u * (64u * r + u32(j));
        let dist = a + span * f32(j + 1) / f32(k + 1);
        let wk = walk(f0, p0, back * dist, vec3<f32>(0.0), vec3<f32>(0.0), p.seam_mode,
                      p.max_walk);
        if (wk.status != 0) {
            outs[o] = 0.0;
            continue;
        }
        let x = point_on_face(wk.f, face_bary(wk.f, wk.q));
        outs[o] = 1.0;
        outs[o + 1u] = bitcast<f32>(wk.f);
        outs[o + 2u] = wk.q.x;
        outs[o + 3u] = wk.q.y;
        outs[o + 4u] = x.x;
        outs[o + 5u] = x.y;
        outs[o + 6u] = x.z;
    }
}
