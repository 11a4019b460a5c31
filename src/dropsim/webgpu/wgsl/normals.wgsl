// Tangent-space normals of the height (maps/normal.py, paper eqs. 30-31): central
// differences of the height in metres (one-sided where a neighbour is off the island and not
// a filled gutter texel, none where neither neighbour is usable), taken to the frame (T, B)
// by the texel's gradient frame G (four planes G00, G01, G10, G11), then (-s gT, -s gB, 1)
// normalised. `hf` is the height with its gutter filled, as plane `plane` of its buffer;
// off the surface the normal is (0, 0, 1). The output holds 3 floats a texel.

struct P { res: i32, plane: i32, strength: f32, _a: f32 }

@group(0) @binding(0) var<uniform> p: P;
@group(0) @binding(1) var<storage, read> hf: array<f32>;
@group(0) @binding(2) var<storage, read> valid: array<i32>;
@group(0) @binding(3) var<storage, read> island: array<i32>;
@group(0) @binding(4) var<storage, read> G: array<f32>;
@group(0) @binding(5) var<storage, read_write> normal: array<f32>;

fn usable(n: i32, jj: i32, ii: i32, moved: bool, isl: i32) -> bool {
    if (!moved) { return false; }
    let k = island[jj * n + ii];
    return k == isl || (k < 0 && valid[jj * n + ii] == 1);
}

fn diff(okm: bool, okp: bool, hm: f32, hc: f32, hp: f32, step: f32) -> f32 {
    if (okm && okp) { return (hp - hm) / (2.0 * step); }
    if (okp) { return (hp - hc) / step; }
    if (okm) { return (hc - hm) / step; }
    return 0.0;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = i32(g.x);
    let j = i32(g.y);
    let n = p.res;
    if (i >= n || j >= n) { return; }
    let t = j * n + i;
    let isl = island[t];
    if (isl < 0) {
        normal[3 * t] = 0.0;
        normal[3 * t + 1] = 0.0;
        normal[3 * t + 2] = 1.0;
        return;
    }
    let b = p.plane * n * n;
    let im = max(i - 1, 0);
    let ip = min(i + 1, n - 1);
    let jm = max(j - 1, 0);
    let jp = min(j + 1, n - 1);
    let step = 1.0 / f32(n);
    let hc = hf[b + t];
    let du = diff(usable(n, j, im, im != i, isl), usable(n, j, ip, ip != i, isl),
                  hf[b + j * n + im], hc, hf[b + j * n + ip], step);
    let dv = diff(usable(n, jm, i, jm != j, isl), usable(n, jp, i, jp != j, isl),
                  hf[b + jm * n + i], hc, hf[b + jp * n + i], step);
    let nn = n * n;
    let gT = G[t] * du + G[nn + t] * dv;
    let gB = G[2 * nn + t] * du + G[3 * nn + t] * dv;
    let v = normalize(vec3<f32>(-p.strength * gT, -p.strength * gB, 1.0));
    normal[3 * t] = v.x;
    normal[3 * t + 1] = v.y;
    normal[3 * t + 2] = v.z;
}
