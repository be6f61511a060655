// interp3: out[b][q][ch] = sum_j w_j * feats[b][idx[b][q][j]][ch], j = 0..2, with
// w_j = (1 / max(d2_j, 1e-10)) / (w_0 + w_1 + w_2), summed in the CPU reference's order.
// One invocation per output element (no loops); the 2-D dispatch folds past 65,535 groups.

struct Params {
    total: u32, // batch * nq * c
    nq: u32,
    ns: u32,
    c: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

@group(0) @binding(0) var<storage, read> idx: array<u32>;
@group(0) @binding(1) var<storage, read> dist2: array<f32>;
@group(0) @binding(2) var<storage, read> feats: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    if (e >= p.total) {
        return;
    }
    let ch = e % p.c;
    let bq = e / p.c; // b * nq + q
    let b = bq / p.nq;
    let base = bq * 3u;
    let w0 = 1.0 / max(dist2[base], 1e-10);
    let w1 = 1.0 / max(dist2[base + 1u], 1e-10);
    let w2 = 1.0 / max(dist2[base + 2u], 1e-10);
    let sum = w0 + w1 + w2;
    let rows = b * p.ns;
    let f0 = feats[(rows + idx[base]) * p.c + ch];
    let f1 = feats[(rows + idx[base + 1u]) * p.c + ch];
    let f2 = feats[(rows + idx[base + 2u]) * p.c + ch];
    out[e] = (w0 / sum) * f0 + (w1 / sum) * f1 + (w2 / sum) * f2;
}
