// matmul_subgroup: the tail of matmul.wgsl (`main`, `matmul_maxpool`) for
// devices whose subgroups are exactly 8 invocations (lavapipe: one 256-bit
// vector), with x shared by subgroup shuffles instead of loaded by every lane.
//
// A subgroup owns a tile of rows x vec4 columns (`matmul_tiles.wgsl`): the
// lane in column j of a row set computes vec4 column (tile * COLS + j) of each
// of the set's ROWS rows. Per COLS input channels each lane loads one x value
// of each of its rows (channel k0 + j), and the k-step kk hands channel k0 + kk
// of a row to every lane of the set with one shuffle, so each load feeds COLS
// lanes x 4 FMAs and each W vec4 feeds ROWS rows. Every output is accumulated from the bias in
// input-channel order, as `matmul.wgsl` and the CPU reference, so the results
// are bit-identical to them where the device does not contract mul + add.
//
// The entry points and the tile layout are in `matmul_tiles.wgsl`, shared
// with `matmul_texture.wgsl`.

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> w: array<vec4<f32>>;

var<private> xl: array<f32, 16>;
var<private> xrow: array<u32, 16>;

// One k-step: channel `kk` of this lane's chunk of every row, times W row `wi`.
fn step(kk: u32, wi: u32, src: u32) {
    let wv = w[wi];
    for (var r = 0u; r < ROWS; r++) {
        acc[r] = acc[r] + subgroupShuffle(xl[r], src + kk) * wv;
    }
}

// acc[r] = act(bias + x[row r] . W[:, col]) for rows r0.. (clamped to `last`).
fn tile(r0: u32, last: u32, col: u32, lane: u32) {
    let b = bias4(col);
    let j = lane & (COLS - 1u);
    let src = lane - j;
    for (var r = 0u; r < ROWS; r++) {
        acc[r] = b;
        xrow[r] = min(r0 + r, last) * p.cin + j;
    }
    let full = p.cin & ~(COLS - 1u);
    var wi = col;
    for (var k0 = 0u; k0 < full; k0 += COLS) {
        for (var r = 0u; r < ROWS; r++) {
            xl[r] = x[xrow[r] + k0];
        }
        for (var kk = 0u; kk < COLS; kk++) {
            step(kk, wi, src);
            wi += p.cout4;
        }
    }
    let rem = p.cin - full;
    if (rem > 0u) {
        // The last lanes of a short chunk read the chunk's last channel (valid memory); never shuffled from.
        for (var r = 0u; r < ROWS; r++) {
            xl[r] = x[xrow[r] + full - j + min(j, rem - 1u)];
        }
        for (var kk = 0u; kk < rem; kk++) {
            step(kk, wi, src);
            wi += p.cout4;
        }
    }
    for (var r = 0u; r < ROWS; r++) {
        acc[r] = act(acc[r]);
    }
}
