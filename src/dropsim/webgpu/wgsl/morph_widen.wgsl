// The closing's row runs widened (maps/bridge.py's widen_rows): dst[j, i] is the extreme (the
// maximum, erode = 0; the minimum, erode = 1) of src[j, i - d], src[j, i] and src[j, i + d]:
// a row extreme over half-width w made one over w + d (exact while d <= 2 w + 1). An index
// past the border is clamped to it, which is exact: the clamped texel's run lies inside the
// wider one and inside the image. One image plane per workgroup z.

struct P { res: i32, d: i32, erode: i32, _a: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

fn extreme(a: f32, b: f32) -> f32 {
    if (p.erode == 0) { return max(a, b); }
    return min(a, b);
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let row = i32(g.z) * n * n + j * n;
    let a = src[row + max(i - p.d, 0)];
    let b = src[row + min(i + p.d, n - 1)];
    dst[row + i] = extreme(extreme(a, src[row + i]), b);
}
