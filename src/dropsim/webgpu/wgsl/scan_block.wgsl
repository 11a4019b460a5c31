// Exclusive prefix sum, first level: each workgroup scans 512 u32 of `data` in place and
// writes its block's total to sums[block]; scan_add.wgsl then adds the scanned totals of the
// blocks before. A raking scan: each of 64 invocations scans 8 consecutive elements in
// registers, one invocation scans the 64 totals in workgroup memory, and each adds its
// total's scan to its 8. O(n) additions and two barriers a block (a tree scan of 512 takes
// 18, and a CPU driver such as SwiftShader runs each barrier as a switch between the
// invocations). u32 arithmetic: totals wrap past 2^32.

struct P { n: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

const B: u32 = 512u;          // elements a block
const T: u32 = 64u;           // invocations a workgroup
const R: u32 = 8u;            // elements an invocation (B / T)
var<workgroup> t: array<u32, 64>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(local_invocation_id) l: vec3<u32>, @builtin(workgroup_id) w: vec3<u32>) {
    let base = w.x * B + l.x * R;
    var v: array<u32, 8>;
    var s = 0u;
    for (var k = 0u; k < R; k++) {
        let x = select(0u, data[base + k], base + k < p.n);
        v[k] = s;
        s += x;
    }
    t[l.x] = s;
    workgroupBarrier();
    if (l.x == 0u) {
        var acc = 0u;
        for (var k = 0u; k < T; k++) {
            let x = t[k];
            t[k] = acc;
            acc += x;
        }
        sums[w.x] = acc;
    }
    workgroupBarrier();
    let off = t[l.x];
    for (var k = 0u; k < R; k++) {
        if (base + k < p.n) { data[base + k] = v[k] + off; }
    }
}
