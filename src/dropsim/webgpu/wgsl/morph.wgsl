// Dilation (erode = 0) or erosion (erode = 1) by a disc (maps/bridge.py's closing): the disc
// is given by the half-width of each of its rows, hw[dy + r] for dy in -r .. r (-1: a row
// with no texel). Texels outside the image count as nothing: they neither raise a maximum nor
// lower a minimum (OpenCV's default border). Max and min are exact: the result is OpenCV's to
// the bit. One image plane per workgroup z.

struct P { res: i32, r: i32, erode: i32, _a: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> hw: array<i32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let base = i32(g.z) * n * n;
    var acc = src[base + j * n + i];
    for (var dy = -p.r; dy <= p.r; dy++) {
        let jj = j + dy;
        let w = hw[dy + p.r];
        if (jj < 0 || jj >= n || w < 0) { continue; }
        let lo = max(i - w, 0);
        let hi = min(i + w, n - 1);
        for (var ii = lo; ii <= hi; ii++) {
            let v = src[base + jj * n + ii];
            if (p.erode == 0) { acc = max(acc, v); } else { acc = min(acc, v); }
        }
    }
    dst[base + j * n + i] = acc;
}
