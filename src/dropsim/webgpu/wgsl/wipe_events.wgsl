// After wipe.wgsl, for a pool that stays on the GPU (the browser package): each slot's wipe
// event applied as the Python host applies it (webgpu/stages.py, WgpuWipeStage): pushed ->
// the film it left to the slot's film total; its mass all left as film -> FREE, its mass to
// the film total; shed into the air -> the film it left, and one detachment (wipe.wgsl has
// put it in the air already). One invocation a slot, each writing its own ledger words only.
//
//   slots: 24 a slot, read and written; outs: 4 a slot (wipe.wgsl's), read; ledger, free,
//   counters: as in surface_events.wgsl

struct P { n: u32, _a: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> slots: array<f32>;
@group(0) @binding(2) var<storage, read> outs: array<f32>;
@group(0) @binding(3) var<storage, read_write> ledger: array<f32>;
@group(0) @binding(4) var<storage, read_write> free: array<u32>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;

//! include lib_pool.wgsl

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let event = i32(outs[4u * i]);
    if (event == 1) {                                   // pushed
        ledger[8u * i + 1u] = ledger[8u * i + 1u] + outs[4u * i + 1u];
    } else if (event == 2) {                            // its mass all left as film
        ledger[8u * i + 1u] = ledger[8u * i + 1u] + slots[24u * i + 15u];
        free_slot(i, p._a);
    } else if (event == 3) {                            // shed into the air
        ledger[8u * i + 1u] = ledger[8u * i + 1u] + outs[4u * i + 1u];
        ledger[8u * i + 2u] = ledger[8u * i + 2u] + 1.0;
    }
}
