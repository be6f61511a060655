// maxpool: out[g][ch] = max_j x[g][j][ch]. One invocation per output element;
// consecutive invocations read consecutive channels.

struct Params {
    g: u32,
    k: u32,
    c: u32,
    _pad: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    if (e >= p.g * p.c) {
        return;
    }
    let ch = e % p.c;
    let gi = e / p.c;
    let base = gi * p.k * p.c + ch;
    // Start from -inf and compare strictly, as the reference does.
    var m = bitcast<f32>(0xff800000u);
    for (var j = 0u; j < p.k; j = j + 1u) {
        let v = x[base + j * p.c];
        if (v > m) {
            m = v;
        }
    }
    out[e] = m;
}
