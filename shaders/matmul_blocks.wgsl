// matmul_blocks: the portable tail of matmul.wgsl. Register blocking: one
// invocation computes 4 rows x 8 output channels (two vec4 columns of the
// packed weights), reading W rows as vec4 and x as scalars, so cin needs no
// alignment. Consecutive invocations take consecutive column blocks of the
// same rows, so a workgroup's W reads are contiguous and its x reads repeat
// the same rows.

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> w: array<vec4<f32>>;

// A 4 x 8 block of outputs: rows at x offsets x0..x3, vec4 columns c0 and c1.
struct Block {
    a00: vec4<f32>, a01: vec4<f32>,
    a10: vec4<f32>, a11: vec4<f32>,
    a20: vec4<f32>, a21: vec4<f32>,
    a30: vec4<f32>, a31: vec4<f32>,
}

fn block(x0: u32, x1: u32, x2: u32, x3: u32, c0: u32, c1: u32) -> Block {
    let b0 = bias4(c0);
    let b1 = bias4(c1);
    var a00 = b0; var a01 = b1;
    var a10 = b0; var a11 = b1;
    var a20 = b0; var a21 = b1;
    var a30 = b0; var a31 = b1;
    var wi = c0;
    let dc = c1 - c0;
    for (var i = 0u; i < p.cin; i = i + 1u) {
        let w0 = w[wi];
        let w1 = w[wi + dc];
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
    return Block(act(a00), act(a01), act(a10), act(a11), act(a20), act(a21), act(a30), act(a31));
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let cb = e % p.col_blocks;
    let r0 = (e / p.col_blocks) * 4u;
    if (r0 >= p.rows) {
        return;
    }
    let c0 = cb * 2u;
    // The second column block may lie past cout4 (odd cout4): read a valid
    // column instead and drop the result when storing.
    let c1 = min(c0 + 1u, p.cout4 - 1u);
    // Rows past the end read the last row (valid memory); their results are dropped.
    let last = p.rows - 1u;
    let t = block(r0 * p.cin, min(r0 + 1u, last) * p.cin, min(r0 + 2u, last) * p.cin, min(r0 + 3u, last) * p.cin, c0, c1);
    store4(r0, c0, t.a00);
    store4(r0 + 1u, c0, t.a10);
    store4(r0 + 2u, c0, t.a20);
    store4(r0 + 3u, c0, t.a30);
    if (c0 + 1u < p.cout4) {
        store4(r0, c0 + 1u, t.a01);
        store4(r0 + 1u, c0 + 1u, t.a11);
        store4(r0 + 2u, c0 + 1u, t.a21);
        store4(r0 + 3u, c0 + 1u, t.a31);
    }
}

@compute @workgroup_size(WG)
fn matmul_maxpool(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let cb = e % p.col_blocks;
    let g = e / p.col_blocks;
    if (g >= p.groups) {
        return;
    }
    let c0 = cb * 2u;
    let c1 = min(c0 + 1u, p.cout4 - 1u);
    let first = g * p.k;
    let last = first + p.k - 1u;
    var m0 = vec4<f32>(bitcast<f32>(0xff800000u));
    var m1 = m0;
    // Blocks of 4 neighbours; a short last block repeats the group's last row,
    // which leaves the maximum unchanged.
    for (var j = 0u; j < p.k; j = j + 4u) {
        let r = first + j;
        let t = block(r * p.cin, min(r + 1u, last) * p.cin, min(r + 2u, last) * p.cin, min(r + 3u, last) * p.cin, c0, c1);
        m0 = max(m0, max(max(t.a00, t.a10), max(t.a20, t.a30)));
        m1 = max(m1, max(max(t.a01, t.a11), max(t.a21, t.a31)));
    }
    // Output row g of [groups][cout].
    let o = c0 * 4u;
    let base = g * p.cout;
    y[base + o] = m0.x;
    if (o + 1u < p.cout) { y[base + o + 1u] = m0.y; }
    if (o + 2u < p.cout) { y[base + o + 2u] = m0.z; }
    if (o + 3u < p.cout) { y[base + o + 3u] = m0.w; }
    if (c0 + 1u < p.cout4) {
        let o1 = o + 4u;
        if (o1 < p.cout) { y[base + o1] = m1.x; }
        if (o1 + 1u < p.cout) { y[base + o1 + 1u] = m1.y; }
        if (o1 + 2u < p.cout) { y[base + o1 + 2u] = m1.z; }
        if (o1 + 3u < p.cout) { y[base + o1 + 3u] = m1.w; }
    }
}
