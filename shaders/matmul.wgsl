// matmul: y[r][o] = act(bias[o] + sum_i x[r][i] * w[i][o]).
//
// Register blocking: one invocation computes 4 rows x 8 output channels (two
// vec4 columns of the packed weights), reading W rows as vec4 and x as
// scalars, so cin needs no alignment. Weights are packed by the launcher's
// `pack_weights` to `[cin][cout4]` with cout4 = cout rounded up to 4 (zero
// padding). Each output is accumulated from the bias in input-channel order,
// the same order as the CPU reference.
//
// Consecutive invocations take consecutive column blocks of the same rows, so a
// workgroup's W reads are contiguous and its x reads repeat the same rows.

struct Params {
    rows: u32,
    cin: u32,
    cout: u32,
    cout4: u32,      // vec4 columns per W row (cout rounded up to 4, / 4)
    col_blocks: u32, // ceil(cout4 / 2)
    has_bias: u32,   // a uniform, not an override: binding 2 must stay in the layout
    _pad1: u32,
    _pad2: u32,
}

override RELU: bool = false;

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> w: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

const WG: u32 = 64u;

fn bias4(c4: u32) -> vec4<f32> {
    if (p.has_bias == 0u) {
        return vec4<f32>(0.0);
    }
    let o = c4 * 4u;
    var b = vec4<f32>(0.0);
    b.x = bias[o];
    if (o + 1u < p.cout) { b.y = bias[o + 1u]; }
    if (o + 2u < p.cout) { b.z = bias[o + 2u]; }
    if (o + 3u < p.cout) { b.w = bias[o + 3u]; }
    return b;
}

fn act(v: vec4<f32>) -> vec4<f32> {
    if (RELU) {
        return max(v, vec4<f32>(0.0));
    }
    return v;
}

// Writes the valid lanes of one vec4 of outputs of row r.
fn store4(r: u32, c4: u32, v: vec4<f32>) {
    if (r >= p.rows || c4 >= p.cout4) {
        return;
    }
    let o = c4 * 4u;
    let base = r * p.cout + o;
    let a = act(v);
    y[base] = a.x;
    if (o + 1u < p.cout) { y[base + 1u] = a.y; }
    if (o + 2u < p.cout) { y[base + 2u] = a.z; }
    if (o + 3u < p.cout) { y[base + 3u] = a.w; }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let cb = e % p.col_blocks;
    let rb = e / p.col_blocks;
    let r0 = rb * 4u;
    if (r0 >= p.rows) {
        return;
    }
    let c0 = cb * 2u;
    // The second column block may lie past cout4 (odd cout4): read a valid
    // column instead and drop the result when storing.
    let c1 = min(c0 + 1u, p.cout4 - 1u);
    // Rows past the end read the last row (valid memory); their results are dropped.
    let last = p.rows - 1u;
    let x0 = r0 * p.cin;
    let x1 = min(r0 + 1u, last) * p.cin;
    let x2 = min(r0 + 2u, last) * p.cin;
    let x3 = min(r0 + 3u, last) * p.cin;

    let b0 = bias4(c0);
    let b1 = bias4(c1);
    var a00 = b0; var a01 = b1;
    var a10 = b0; var a11 = b1;
    var a20 = b0; var a21 = b1;
    var a30 = b0; var a31 = b1;

    var wi = c0;
    for (var i = 0u; i < p.cin; i = i + 1u) {
        let w0 = w[wi];
        let w1 = w[wi + (c1 - c0)];
        let v0 = x[x0 + i];
        let v1 = x[x1 + i];
        let v2 = x[x2 + i];
        let v3 = x[x3 + i];
        a00 = a00 + v0 * w0; a01 = a01 + v0 * w1;
        a10 = a10 + v1 * w0; a11 = a11 + v1 * w1;
        a20 = a20 + v2 * w0; a21 = a21 + v2 * w1;
        a30 = a30 + v3 * w0; a31 = a31 + v3 * w1;
        wi = wi + p.cout4;
    }

    store4(r0, c0, a00);
    store4(r0 + 1u, c0, a10);
    store4(r0 + 2u, c0, a20);
    store4(r0 + 3u, c0, a30);
    if (c0 + 1u < p.cout4) {
        store4(r0, c0 + 1u, a01);
        store4(r0 + 1u, c0 + 1u, a11);
        store4(r0 + 2u, c0 + 1u, a21);
        store4(r0 + 3u, c0 + 1u, a31);
    }
}
