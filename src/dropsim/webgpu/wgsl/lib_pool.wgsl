// The pool on the GPU (the browser package; included by surface_events, air_events, emit and
// emit_commit): slots of surface.wgsl's 24-word layout, a ledger of 8 words a slot, a free
// stack of slot indices and the counters, all read and written only on the GPU between the
// host's readbacks.
//
// counters (atomic u32): 0 the free stack's top, 1 the high-water mark (slots ever used),
//   2 drops refused because the pool was full, 3 and 4 their mass in picograms (1e-12 kg),
//   low and high words of a 64-bit sum (each drop rounded to the nearest pg: the error of
//   the sum is at most 0.5 pg a drop; a drop of up to 4 g fits a word), 5 the merges
//   (coalesce_free.wgsl), 6 the trail droplets laid (trail_lay.wgsl: their ids), 7 the trail
//   droplets that found the pool full.
// The includer declares slots, free and counters (bindings of its own).

const FREE: i32 = 0;
const SURFACE: i32 = 1;
const AIR: i32 = 2;

// Empty slot i and push it on the free stack. ``zero`` is a uniform that is always 0: the id
// of a free slot is -1, whose bits are a NaN, and a NaN may not be a constant f32, so it is
// made from a value the compiler cannot fold.
fn free_slot(i: u32, zero: u32) {
    slots[24u * i] = bitcast<f32>(FREE);
    slots[24u * i + 15u] = 0.0;
    slots[24u * i + 22u] = bitcast<f32>(i32(zero) - 1);
    let top = atomicAdd(&counters[0], 1u);
    free[top] = i;
}
