// A uniform whose first word is a count the GPU made (the browser package, which reads
// nothing back between programs): out = given, with word 0 the least of given[0] (the most
// the next program may take) and count[0]. The host copies `out` into the uniform buffer.

@group(0) @binding(0) var<storage, read> given: array<u32>;
@group(0) @binding(1) var<storage, read> count: array<u32>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

@compute @workgroup_size(16, 1, 1)
fn main(@builtin(local_invocation_index) k: u32) {
    var w = given[k];
    if (k == 0u) { w = min(w, count[0]); }
    out[k] = w;
}
