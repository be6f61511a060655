// gather: out[b][q][j][ch] = src[b][idx[b][q][j]][ch].
// One invocation per pair (q, j), over its c channels; 2-D dispatch, x: the
// pairs of one cloud, y: the cloud (no runtime division).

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
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let b = gid.y;
    if (gid.x >= p.nq * p.k) {
        return;
    }
    let pair = b * p.nq * p.k + gid.x; // (b * nq + q) * k + j
    let read_at = (b * p.ns + idx[pair]) * p.c;
    let write_at = pair * p.c;
    for (var ch = 0u; ch < p.c; ch++) {
        out[write_at + ch] = src[read_at + ch];
    }
}
