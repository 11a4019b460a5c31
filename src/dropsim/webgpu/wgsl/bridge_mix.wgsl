// The liquid bridge's mix (maps/bridge.py): levels L of the blurred coverage; coverage
// max(C, min(L, close(C))), height max(H, min(L * blurred H / blurred C, close(H))), zero off
// the surface. Every buffer but `on` holds two planes: coverage (0) then height (1).

struct P { res: i32, black: f32, inv_gamma: f32, white: f32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> raw: array<f32>;
@group(0) @binding(2) var<storage, read> blurred: array<f32>;
@group(0) @binding(3) var<storage, read> closed: array<f32>;
@group(0) @binding(4) var<storage, read> on: array<i32>;
@group(0) @binding(5) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let t = j * n + i;
    let h = n * n + t;
    if (on[t] == 0) {
        dst[t] = 0.0;
        dst[h] = 0.0;
        return;
    }
    let cb = blurred[t];
    var L = 0.0;
    if (cb * 255.0 > p.black) {
        let x = min((cb * 255.0 - p.black) / (p.white - p.black), 1.0);
        L = pow(x, p.inv_gamma);
    }
    let mean_h = blurred[h] / max(cb, 1.0e-6);
    dst[t] = max(raw[t], min(L, closed[t]));
    dst[h] = max(raw[h], min(L * mean_h, closed[h]));
}
