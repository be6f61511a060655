// gather: out[b][q][j][ch] = src[b][idx[b][q][j]][ch].
// One invocation per output element; the 2-D dispatch folds past 65,535 groups.

struct Params {
    batch: u32,
    ns: u32,
    nq: u32,
    k: u32,
    c: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

@group(0) @binding(0) var<storage, read> src: array<f32>;
@group(0) @binding(1) var<storage, read> idx: array<u32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let total = p.batch * p.nq * p.k * p.c;
    if (e >= total) {
        return;
    }
    let ch = e % p.c;
    let pair = e / p.c;          // (b * nq + q) * k + j
    let b = pair / p.k / p.nq;
    let row = idx[pair];
    out[e] = src[(b * p.ns + row) * p.c + ch];
}
