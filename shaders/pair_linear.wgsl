// pair_linear: out[b][q][j][ch] = act(a[b][q][ch] + p[b][idx[b][q][j]][ch] + n_qj * wn[ch]),
// n_qj = sqrt(|xs[b][idx] - xq[b][q]|^2 + 1e-20) when with_norm.
// One invocation per pair (q, j): the index and norm are computed once for all
// c channels. `main4` (c a multiple of 4, every layer of the network) moves
// four channels per load and store: lavapipe loads storage buffers lane by
// lane, so a vec4 costs about what one f32 does. Dispatch is 2-D (x: pairs of one cloud, y: the cloud) and K is
// an override constant, so no index needs a runtime division. Sum order
// a + p + n*wn (as the CPU reference).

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
// Neighbours per query (= p.k).
override K: u32;

override RELU: bool = false;

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> ps: array<f32>;
@group(0) @binding(2) var<storage, read> idx: array<u32>;
@group(0) @binding(3) var<storage, read> xq: array<f32>;
@group(0) @binding(4) var<storage, read> xs: array<f32>;
@group(0) @binding(5) var<storage, read> wn: array<f32>;
@group(0) @binding(6) var<storage, read_write> out: array<f32>;
@group(0) @binding(7) var<uniform> p: Params;

fn act(v: f32) -> f32 {
    if (RELU) {
        return max(v, 0.0);
    }
    return v;
}

// One pair (q, j) of cloud b, `local` = q * K + j: its row, its query's row,
// its source's row and the norm term (0 without with_norm).
struct Pair {
    pair: u32,
    query: u32,
    source: u32,
    norm: f32,
}

fn pair_at(b: u32, local: u32) -> Pair {
    let pair = b * p.nq * K + local;
    let bq = b * p.nq + local / K;
    let src = b * p.ns + idx[pair];
    var n = 0.0;
    if (p.with_norm != 0u) {
        let dx = xs[src * 3u] - xq[bq * 3u];
        let dy = xs[src * 3u + 1u] - xq[bq * 3u + 1u];
        let dz = xs[src * 3u + 2u] - xq[bq * 3u + 2u];
        n = sqrt(dx * dx + dy * dy + dz * dz + 1e-20);
    }
    return Pair(pair, bq, src, n);
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // gid.x = q * K + j within cloud gid.y.
    if (gid.x >= p.nq * K) {
        return;
    }
    let at = pair_at(gid.y, gid.x);
    let ao = at.query * p.c;
    let po = at.source * p.c;
    let oo = at.pair * p.c;
    for (var ch = 0u; ch < p.c; ch++) {
        var v = a[ao + ch] + ps[po + ch];
        if (p.with_norm != 0u) {
            v = v + at.norm * wn[ch];
        }
        out[oo + ch] = act(v);
    }
}

@group(0) @binding(0) var<storage, read> a4: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> ps4: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> wn4: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out4: array<vec4<f32>>;

// main with four channels at a time (p.groups = c / 4); the same sums per channel.
@compute @workgroup_size(WG)
fn main4(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= p.nq * K) {
        return;
    }
    let at = pair_at(gid.y, gid.x);
    let g = p.groups;
    let ao = at.query * g;
    let po = at.source * g;
    let oo = at.pair * g;
    for (var ch = 0u; ch < g; ch++) {
        var v = a4[ao + ch] + ps4[po + ch];
        if (p.with_norm != 0u) {
            v = v + at.norm * wn4[ch];
        }
        if (RELU) {
            v = max(v, vec4<f32>(0.0));
        }
        out4[oo + ch] = v;
    }
}
