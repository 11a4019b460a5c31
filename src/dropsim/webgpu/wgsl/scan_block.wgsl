// Exclusive prefix sum, first level (Blelloch's work-efficient scan): each workgroup of 256
// invocations scans 512 u32 of `data` in workgroup memory (an up-sweep that builds partial
// sums in a balanced tree, then a down-sweep), writes the scan back in place and its block's
// total to sums[block]. scan_add.wgsl then adds the scanned totals of the blocks before.
// O(n) additions in all, 2 log2(512) barriers a block.

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

const B: u32 = 512u;
var<workgroup> t: array<u32, 512>;

@compute @workgroup_size(256, 1, 1)
fn main(@builtin(local_invocation_id) l: vec3<u32>, @builtin(workgroup_id) w: vec3<u32>) {
    let base = w.x * B;
    let a = 2u * l.x;
    let b = a + 1u;
    t[a] = select(0u, data[base + a], base + a < p.n);
    t[b] = select(0u, data[base + b], base + b < p.n);
    var off = 1u;
    for (var d = B >> 1u; d > 0u; d >>= 1u) {               // up-sweep
        workgroupBarrier();
        if (l.x < d) {
            let ai = off * (a + 1u) - 1u;
            let bi = off * (a + 2u) - 1u;
            t[bi] += t[ai];
        }
        off <<= 1u;
    }
    workgroupBarrier();
    if (l.x == 0u) {
        sums[w.x] = t[B - 1u];
        t[B - 1u] = 0u;
    }
    for (var d = 1u; d < B; d <<= 1u) {                     // down-sweep
        off >>= 1u;
        workgroupBarrier();
        if (l.x < d) {
            let ai = off * (a + 1u) - 1u;
            let bi = off * (a + 2u) - 1u;
            let x = t[ai];
            t[ai] = t[bi];
            t[bi] += x;
        }
    }
    workgroupBarrier();
    if (base + a < p.n) { data[base + a] = t[a]; }
    if (base + b < p.n) { data[base + b] = t[b]; }
}
