// The gutter (maps/gutter.py): every texel just off an island that stands for the partner
// island across a seam takes its partner texel's value; every other texel keeps its own.
// Images are planes of res * res f32 (row j = v, column i = u, index j * res + i), one plane
// per workgroup z.

struct P { res: i32, _a: i32, _b: i32, _c: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> gutter_src: array<i32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    if (i >= p.res || j >= p.res) { return; }
    let t = j * p.res + i;
    let base = i32(g.z) * p.res * p.res;
    let s = gutter_src[t];
    if (s >= 0) {
        dst[base + t] = src[base + s];
    } else {
        dst[base + t] = src[base + t];
    }
}
