// attention: out[g][ch] = sum_j softmax_j(logits[g][.][ch]) * values[g][j][ch],
// softmax with the maximum subtracted. One invocation per output element, two
// passes over k (max, then exp-weighted sums), in the reference's order.

struct Params {
    g: u32,
    k: u32,
    c: u32,
    _pad: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

@group(0) @binding(0) var<storage, read> logits: array<f32>;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    if (e >= p.g * p.c) {
        return;
    }
    let ch = e % p.c;
    let base = (e / p.c) * p.k * p.c + ch;
    var m = logits[base];
    for (var j = 1u; j < p.k; j = j + 1u) {
        m = max(m, logits[base + j * p.c]);
    }
    var den = 0.0;
    var num = 0.0;
    for (var j = 0u; j < p.k; j = j + 1u) {
        let at = base + j * p.c;
        let w = exp(logits[at] - m);
        den = den + w;
        num = num + w * values[at];
    }
    out[e] = num / den;
}
