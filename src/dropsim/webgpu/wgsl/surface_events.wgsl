// After surface.wgsl, for a pool that stays on the GPU (the browser package): each slot's event
// applied as the Python host applies it (webgpu/stages.py, WgpuSurfaceStep): detached -> the
// slot goes to the air (phase AIR, the program already wrote its world position and
// velocity); evaporated away -> FREE, its last mass to the slot's evaporated total; joined the
// film -> FREE, its mass to the slot's film total; this step's evaporation (slot word 21) of a
// droplet that stayed or detached added to the evaporated total. One invocation a slot, each
// writing its own ledger words only, so no atomics: the budget is the host's sum of the
// ledger (in float64). surface.wgsl zeroes every slot's event and word 21 and has already put
// a detached droplet in the air, so each slot is read by its event, not its phase.
//
// Buffers (32-bit words):
//   slots:  24 a slot (surface.wgsl's layout), read and written
//   outs:    8 a slot (surface.wgsl's), read: event in word 0
//   ledger:  4 a slot, read and written: evaporated (kg), film (kg), detached (count), 0

struct P { n: u32, _a: u32, _b: u32, _c: u32, }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> slots: array<f32>;
@group(0) @binding(2) var<storage, read> outs: array<f32>;
@group(0) @binding(3) var<storage, read_write> ledger: array<f32>;

const FREE: i32 = 0;
const SURFACE: i32 = 1;
const AIR: i32 = 2;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let event = i32(outs[8u * i]);
    // id -1 (free): the bits of -1 are a NaN, which may not be a constant f32, so from p._a
    // (always 0) where the compiler cannot fold it
    let no_id = bitcast<f32>(i32(p._a) - 1);
    let m = slots[24u * i + 15u];
    if (event == 1) {                                   // detached (after evaporating)
        slots[24u * i] = bitcast<f32>(AIR);             // (as surface.wgsl left it)
        ledger[4u * i] = ledger[4u * i] + slots[24u * i + 21u];
        ledger[4u * i + 2u] = ledger[4u * i + 2u] + 1.0;
    } else if (event == 2) {                            // evaporated away
        ledger[4u * i] = ledger[4u * i] + m;
        slots[24u * i] = bitcast<f32>(FREE);
        slots[24u * i + 15u] = 0.0;
        slots[24u * i + 22u] = no_id;
    } else if (event == 3) {                            // joined the film
        ledger[4u * i + 1u] = ledger[4u * i + 1u] + m;
        slots[24u * i] = bitcast<f32>(FREE);
        slots[24u * i + 15u] = 0.0;
        slots[24u * i + 22u] = no_id;
    } else {
        ledger[4u * i] = ledger[4u * i] + slots[24u * i + 21u];
    }
}
