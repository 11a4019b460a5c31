// One pass of the bridge's separable Gaussian blur (maps/bridge.py): along rows (axis 0) or
// columns (axis 1), weights w[0 .. 2 radius], the border clamped (OpenCV's BORDER_REPLICATE).
// One image plane per workgroup z.

struct P { res: i32, radius: i32, axis: i32, _a: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let base = i32(g.z) * n * n;
    var acc = 0.0;
    for (var k = -p.radius; k <= p.radius; k++) {
        var ii = i;
        var jj = j;
        if (p.axis == 0) { ii = clamp(i + k, 0, n - 1); } else { jj = clamp(j + k, 0, n - 1); }
        acc += w[k + p.radius] * src[base + jj * n + ii];
    }
    dst[base + j * n + i] = acc;
}
