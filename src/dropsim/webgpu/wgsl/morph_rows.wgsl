// The closing's disc from its row runs (maps/bridge.py's extreme_rows): out[j, i] becomes the
// extreme (the maximum, erode = 0; the minimum, erode = 1) of itself (nothing when first = 1)
// and of runs[j + dy, i] for the disc's rows dy (dys, count of them) whose run has the
// half-width `runs` was widened to (morph_widen.wgsl); rows outside the image are left out,
// as OpenCV's default morphology border. Max and min are exact: with the widening steps of
// bridge.py's disc_plan the result is cv2.dilate's and cv2.erode's to the bit, in about 3
// reads a step and one a row instead of one per texel of the disc. One image plane per
// workgroup z.

struct P { res: i32, erode: i32, first: i32, count: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> runs: array<f32>;
@group(0) @binding(2) var<storage, read> dys: array<i32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let base = i32(g.z) * n * n;
    var acc = out[base + j * n + i];
    if (p.first == 1) {
        acc = select(3.0e38, -3.0e38, p.erode == 0);
    }
    for (var k = 0; k < p.count; k++) {
        let jj = j + dys[k];
        if (jj >= 0 && jj < n) {
            let v = runs[base + jj * n + i];
            if (p.erode == 0) { acc = max(acc, v); } else { acc = min(acc, v); }
        }
    }
    out[base + j * n + i] = acc;
}
