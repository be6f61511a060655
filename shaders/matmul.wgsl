// matmul: y[r][o] = act(bias[o] + sum_i x[r][i] * w[i][o]), and matmul_maxpool,
// the same product followed by a max over groups of k consecutive rows (the
// last layer of a set-conv MLP and its pooling) without writing the
// [groups * k][cout] tensor.
//
// This file is the shared part; a module is it plus one tail with the entry
// points `main` and `matmul_maxpool` and the declarations of x (binding 0)
// and w (binding 1): `matmul_blocks.wgsl` (portable register blocks),
// `matmul_subgroup.wgsl` (subgroups of 8, x shared by shuffles) or
// `matmul_texture.wgsl` (the same with x and W in flat textures).
// Weights are packed by the launcher's `pack_weights` to `[cin][cout4]` with
// cout4 = cout rounded up to 4 (zero padding), read as vec4 rows. Both tails
// accumulate each output from the bias in input-channel order, as the CPU
// reference does, so they give the same bits.

struct Params {
    rows: u32,
    cin: u32,
    cout: u32,
    cout4: u32,      // vec4 columns per W row (cout rounded up to 4, / 4)
    col_blocks: u32, // column blocks: ceil(cout4 / 2) (matmul_blocks), ceil(cout4 / COLS) (the subgroup tails)
    has_bias: u32,   // a uniform, not an override: binding 2 must stay in the layout
    k: u32,          // matmul_maxpool: rows per group (rows = groups * k)
    groups: u32,     // matmul_maxpool: output rows
}

override RELU: bool = false;

@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

override WG: u32;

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

// Writes the valid lanes of one vec4 of (activated) outputs of row r.
fn store4(r: u32, c4: u32, v: vec4<f32>) {
    if (r >= p.rows || c4 >= p.cout4) {
        return;
    }
    let o = c4 * 4u;
    let base = r * p.cout + o;
    y[base] = v.x;
    if (o + 1u < p.cout) { y[base + 1u] = v.y; }
    if (o + 2u < p.cout) { y[base + 2u] = v.z; }
    if (o + 3u < p.cout) { y[base + 3u] = v.w; }
}

