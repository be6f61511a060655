// pair_mlp_pool: the whole per-neighbour MLP of a narrow set conv layer in
// one pass (sa1 layers 0 and 1: [16,16,32] and [32,32,64]). For centre q of
// cloud b and each of its K neighbours s = idx[b][q][j]:
//   h0 = relu(a[b][q] + ps[b][s])     (pair_linear: the split first layer)
//   h1 = relu(h0 W1 + b1)             (matmul)
//   h2 = relu(h1 W2 + b2)             (matmul)
// and out[b][q] = the max over j of h2 (matmul_maxpool), so the K
// per-neighbour rows of h0 and h1 are never written or read back.
//
// A template: the launcher (src/kernels/pair_mlp_pool.rs) writes the body of
// `mlp` for one layer's weights, as straight-line code with every weight a
// literal (its exact bits, through bitcast). One invocation per centre, so
// the 8 lanes of a lavapipe vector take 8 centres and each weight is one
// constant operand of a multiply; read from any buffer, a weight costs a
// load (lane by lane from storage, a bounds-checked load and broadcast from
// a uniform block) per 8 multiplies. Every sum starts from the bias and
// adds the products in input-channel order, left to right (as matmul_cpu
// and the matmul kernels): the same bits as the three kernels where mul +
// add is not contracted.
//
// Trusted (no naga loop bounding or index clamping): the centre is clamped
// to the last one (past-the-end invocations write nothing), the neighbour
// index to the cloud's sources; the loops run to the constants K and Q0,
// Q2 (the widths in vec4s, at most MAX_Q), and `mlp` indexes only below them.

struct Params {
    batch: u32,
    nq: u32,    // centres per cloud
    ns: u32,    // sources per cloud
    _pad: u32,
}

override WG: u32;
// Neighbours per centre.
override K: u32;
// Widths in vec4s: h0 (conv0's output) and h2 (conv2's); the launcher
// checks them against the generated code.
override Q0: u32;
override Q2: u32;
const MAX_Q: u32 = 16u;

@group(0) @binding(0) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> ps: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> idx: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<vec4<f32>>;
@group(0) @binding(4) var<uniform> p: Params;

var<private> h0: array<vec4<f32>, MAX_Q>;
var<private> best: array<vec4<f32>, MAX_Q>;

// Layers 1 and 2 on h0, max-pooled into best (generated).
fn mlp() {
    // @generated
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = gid.y * p.nq + min(gid.x, p.nq - 1u);
    var av: array<vec4<f32>, MAX_Q>;
    for (var i = 0u; i < Q0; i++) {
        av[i] = a[row * Q0 + i];
    }
    // The max of ReLU outputs (never below 0).
    for (var o = 0u; o < Q2; o++) {
        best[o] = vec4<f32>(0.0);
    }
    let first = gid.y * p.ns;
    let last = p.ns - 1u;
    for (var j = 0u; j < K; j++) {
        let s = first + min(idx[row * K + j], last);
        for (var i = 0u; i < Q0; i++) {
            h0[i] = max(av[i] + ps[s * Q0 + i], vec4<f32>(0.0));
        }
        mlp();
    }
    if (gid.x < p.nq) {
        for (var o = 0u; o < Q2; o++) {
            out[row * Q2 + o] = best[o];
        }
    }
}
