// The wetness in the page, before strokes.wgsl (maps/painter.py's age_wetness): each texel's
// wetness times `factor`, 0.5 to the power of the time since the last paint over the
// half-life (the host computes it in float64 and rounds it to float32, as the painter does).

struct P { n: u32, factor: f32, _a: u32, _b: u32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read_write> wet: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    wet[i] = wet[i] * p.factor;
}
