// After air.wgsl, for a pool that stays on the GPU (the browser package): each air slot's
// outcome applied as the Python host applies it (webgpu/stages.py, WgpuAirStep, and the Warp
// engine's convert.attach): flying -> its new x, v, a, age; landed -> a surface droplet at the
// hit, its velocity the tangential part of its velocity relative to the surface point (the
// body's frame turning at omega), its impact's normal momentum to the ledger; lost -> FREE,
// its mass to the ledger, the slot on the free stack. One invocation a slot.
//
// Buffers (32-bit words):
//   slots:   24 a slot (surface.wgsl's layout), read and written
//   drops:   12 a slot (air.wgsl's), read; hits: 8 a slot (air.wgsl's), read
//   bodies:  24 a body (air.wgsl's): rotation (9, row-major, world from object), translation,
//            linear velocity, angular velocity (world), face offset, ...
//   corners:  8 a corner (surface.wgsl's): pos (3), uv (2), normal (3)
//   ledger, free, counters: lib_pool.wgsl's

struct P { n: u32, _a: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> slots: array<f32>;
@group(0) @binding(2) var<storage, read> drops: array<f32>;
@group(0) @binding(3) var<storage, read> hits: array<f32>;
@group(0) @binding(4) var<storage, read> bodies: array<f32>;
@group(0) @binding(5) var<storage, read> corners: array<f32>;
@group(0) @binding(6) var<storage, read_write> ledger: array<f32>;
@group(0) @binding(7) var<storage, read_write> free: array<u32>;
@group(0) @binding(8) var<storage, read_write> counters: array<atomic<u32>>;

//! include lib_pool.wgsl

const LANDED: i32 = 1;
const LOST: i32 = 2;

fn bv3(at: u32) -> vec3<f32> {
    return vec3<f32>(bodies[at], bodies[at + 1u], bodies[at + 2u]);
}

fn dv3(at: u32) -> vec3<f32> {
    return vec3<f32>(drops[at], drops[at + 1u], drops[at + 2u]);
}

fn set3(at: u32, v: vec3<f32>) {
    slots[at] = v.x;
    slots[at + 1u] = v.y;
    slots[at + 2u] = v.z;
}

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let s = 24u * i;
    if (bitcast<i32>(slots[s]) != AIR) { return; }
    let d = 12u * i;
    let status = i32(hits[8u * i]);
    slots[s + 16u] = drops[d + 11u];                        // age
    if (status == LOST) {
        ledger[8u * i + 3u] = ledger[8u * i + 3u] + slots[s + 15u];
        set3(s + 6u, vec3<f32>(0.0));
        free_slot(i, p._a);
        return;
    }
    if (status != LANDED) {                                 // flying
        set3(s + 12u, dv3(d));
        set3(s + 6u, dv3(d + 4u));
        set3(s + 9u, dv3(d + 8u));
        return;
    }
    let b = u32(bitcast<i32>(hits[8u * i + 1u]));
    let gf = u32(bitcast<i32>(hits[8u * i + 2u]));
    let l = vec3<f32>(hits[8u * i + 3u], hits[8u * i + 4u], 1.0 - hits[8u * i + 3u] - hits[8u * i + 4u]);
    var uv = vec2<f32>(0.0);
    var nrm = vec3<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        let c = 8u * (3u * gf + k);
        uv = uv + l[k] * vec2<f32>(corners[c + 3u], corners[c + 4u]);
        nrm = nrm + l[k] * vec3<f32>(corners[c + 5u], corners[c + 6u], corners[c + 7u]);
    }
    nrm = normalize(nrm);
    let r = 24u * b;
    let Rt = mat3x3<f32>(bv3(r), bv3(r + 3u), bv3(r + 6u));  // R's rows as columns: R^T
    let trans = bv3(r + 9u);
    let xh = dv3(d);
    let rel = dv3(d + 4u) - bv3(r + 12u) - cross(bv3(r + 15u), xh - trans);
    let vo = Rt * rel;
    let vn = dot(vo, nrm);
    slots[s] = bitcast<f32>(SURFACE);
    slots[s + 1u] = bitcast<f32>(i32(gf));
    slots[s + 2u] = bitcast<f32>(0);
    slots[s + 4u] = uv.x;
    slots[s + 5u] = uv.y;
    set3(s + 12u, Rt * (xh - trans));
    set3(s + 6u, vo - vn * nrm);
    set3(s + 9u, vec3<f32>(0.0));
    slots[s + 17u] = 0.0;
    ledger[8u * i + 4u] = ledger[8u * i + 4u] + 1.0;
    ledger[8u * i + 5u] = ledger[8u * i + 5u] + slots[s + 15u] * abs(vn);
}
