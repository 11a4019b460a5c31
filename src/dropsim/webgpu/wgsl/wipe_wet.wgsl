// A wiper's blade over the page's wetness (maps/wipe.py's TexelWipe.apply), after
// strokes.wgsl and before wet_over.wgsl: each texel of the blade's band (its distance from
// the pivot across the axis between the blade's inner and outer radius; the host lists
// them, with their angle psi about the pivot from the rest direction and the faint streak
// a worn blade leaves there) that the blade passed over since the last paint (psi, taken to
// within pi of the swept range's middle, in [lo, hi]) keeps at most that streak's wetness.
// One invocation a texel of the band.

struct P { n: u32, lo: f32, hi: f32, mid: f32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> texel: array<i32>;
@group(0) @binding(2) var<storage, read> psi: array<f32>;
@group(0) @binding(3) var<storage, read> residual: array<f32>;
@group(0) @binding(4) var<storage, read_write> wet: array<f32>;

const PI: f32 = 3.14159265358979;
const TAU: f32 = 6.28318530717959;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.y * 65535u * 64u + g.x;
    if (i >= p.n) { return; }
    let x = psi[i] - p.mid + PI;
    let a = p.mid + (x - TAU * floor(x / TAU)) - PI;      // (numpy's %: a floored modulo)
    if (a >= p.lo && a <= p.hi) {
        let k = texel[i];
        wet[k] = min(wet[k], residual[i]);
    }
}
