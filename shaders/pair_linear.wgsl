// pair_linear: out[b][q][j][ch] = act(a[b][q][ch] + p[b][idx[b][q][j]][ch] + n_qj * wn[ch]),
// n_qj = sqrt(|xs[b][idx] - xq[b][q]|^2 + 1e-20) when with_norm.
// One invocation per (pair, 4 consecutive channels): the index and norm are
// computed once for four outputs. Sum order a + p + n*wn (as the CPU reference).

struct Params {
    batch: u32,
    nq: u32,
    ns: u32,
    k: u32,
    c: u32,
    groups: u32,     // ceil(c / 4)
    with_norm: u32,
    _pad: u32,
}

// Invocations per workgroup: set by the launcher (src/kernels), the one place it is defined.
override WG: u32;

override RELU: bool = false;

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> ps: array<f32>;
@group(0) @binding(2) var<storage, read> idx: array<u32>;
@group(0) @binding(3) var<storage, read> xq: array<f32>;
@group(0) @binding(4) var<storage, read> xs: array<f32>;
@group(0) @binding(5) var<storage, read> wn: array<f32>;
@group(0) @binding(6) var<storage, read_write> out: array<f32>;
@group(0) @binding(7) var<uniform> p: Params;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let pairs = p.batch * p.nq * p.k;
    let cg = e % p.groups;
    let pair = e / p.groups;      // (b * nq + q) * k + j
    if (pair >= pairs) {
        return;
    }
    let bq = pair / p.k;          // b * nq + q
    let b = bq / p.nq;
    let src = b * p.ns + idx[pair];
    var n = 0.0;
    if (p.with_norm != 0u) {
        let dx = xs[src * 3u] - xq[bq * 3u];
        let dy = xs[src * 3u + 1u] - xq[bq * 3u + 1u];
        let dz = xs[src * 3u + 2u] - xq[bq * 3u + 2u];
        n = sqrt(dx * dx + dy * dy + dz * dz + 1e-20);
    }
    let ch0 = cg * 4u;
    let end = min(ch0 + 4u, p.c);
    for (var ch = ch0; ch < end; ch = ch + 1u) {
        var v = a[bq * p.c + ch] + ps[src * p.c + ch];
        if (p.with_norm != 0u) {
            v = v + n * wn[ch];
        }
        if (RELU) {
            v = max(v, 0.0);
        }
        out[pair * p.c + ch] = v;
    }
}
