// The wetness in the page, after strokes.wgsl (maps/painter.py's _wet_over): each texel at
// least the coverage (`maps`' first plane, its gutter filled), then each gutter texel at
// least its partner's (gutter_src: -1 where none), written into `dst` (the host swaps the
// two wetness buffers each paint): the partner's value is made here from the inputs, so no
// invocation reads another's output.

struct P { res: i32, _a: i32, _b: i32, _c: i32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> wet: array<f32>;
@group(0) @binding(2) var<storage, read> maps: array<f32>;
@group(0) @binding(3) var<storage, read> gutter_src: array<i32>;
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let R = p.res;
    if (i32(g.x) >= R || i32(g.y) >= R) { return; }
    let i = i32(g.y) * R + i32(g.x);
    var v = max(wet[i], maps[i]);
    let s = gutter_src[i];
    if (s >= 0) { v = max(v, max(wet[s], maps[s])); }
    dst[i] = v;
}
