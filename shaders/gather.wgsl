// gather: out[b][q][j][ch] = src[b][idx[b][q][j]][ch] - center[b][q][ch] (centre optional).
// One invocation per output element; the 2-D dispatch folds past 65,535 groups.

struct Params {
    batch: u32,
    ns: u32,
    nq: u32,
    k: u32,
    c: u32,
    has_center: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> src: array<f32>;
@group(0) @binding(1) var<storage, read> idx: array<u32>;
@group(0) @binding(2) var<storage, read> center: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * 256u;
    let total = p.batch * p.nq * p.k * p.c;
    if (e >= total) {
        return;
    }
    let ch = e % p.c;
    let pair = e / p.c;          // (b * nq + q) * k + j
    let bq = pair / p.k;         // b * nq + q
    let b = bq / p.nq;
    let row = idx[pair];
    var v = src[(b * p.ns + row) * p.c + ch];
    if (p.has_center != 0u) {
        v = v - center[bq * p.c + ch];
    }
    out[e] = v;
}
