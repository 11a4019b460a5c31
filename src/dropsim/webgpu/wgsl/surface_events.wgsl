// After surface.wgsl, for a pool that stays on the GPU (the browser package): each slot's event
// applied as the Python host applies it (webgpu/stages.py, WgpuSurfaceStep): detached -> the
// slot goes to the air (phase AIR; the program already wrote its world position and
// velocity); evaporated away -> FREE, its last mass to the slot's evaporated total; joined the
// film -> FREE, its mass to the slot's film total; a freed slot goes on the free stack. This
// step's evaporation (slot word 21) of a droplet that stayed or detached is added to the
// evaporated total. surface.wgsl zeroes every slot's event and word 21 and has already put a
// detached droplet in the air, so a slot is read by its event, not its phase. One invocation
// a slot, each writing its own ledger words only: no float atomics (the budget is the host's
// float64 sum of the ledger); the free stack's top is an integer atomicAdd (exact).
//
// Buffers (32-bit words):
//   slots:  24 a slot (surface.wgsl's layout), read and written
//   outs:    8 a slot (surface.wgsl's), read: event in word 0
//   ledger:  8 a slot, read and written (lib_pool.wgsl): evaporated (kg), film (kg),
//            detached (count), lost (kg), landed (count), absorbed normal momentum (kg m/s),
//            0, 0
//   free:    the free stack (slot indices), written; counters: lib_pool.wgsl's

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
    let event = i32(outs[8u * i]);
    let m = slots[24u * i + 15u];
    if (event == 1) {                                   // detached (after evaporating)
        slots[24u * i] = bitcast<f32>(AIR);             // (as surface.wgsl left it)
        ledger[8u * i] = ledger[8u * i] + slots[24u * i + 21u];
        ledger[8u * i + 2u] = ledger[8u * i + 2u] + 1.0;
    } else if (event == 2) {                            // evaporated away
        ledger[8u * i] = ledger[8u * i] + m;
        free_slot(i, p._a);
    } else if (event == 3) {                            // joined the film
        ledger[8u * i + 1u] = ledger[8u * i + 1u] + m;
        free_slot(i, p._a);
    } else {
        ledger[8u * i] = ledger[8u * i] + slots[24u * i + 21u];
    }
}
