// matmul_texture: the subgroup tail of matmul.wgsl (see `matmul_subgroup.wgsl`)
// with x and W read from flat textures (`src/gpu/texture.rs`: four values per
// rgba32float texel, 2,048 texels per texture row) instead of storage buffers:
// lavapipe fetches a texel with one 16-byte load per lane, where it loads a
// storage buffer lane by lane with a bounds check and branch per value.
//
// Needs cin a multiple of 4, so that a texel never spans two rows of x. Per
// round of 4 COLS input channels the lane in column j of a row set fetches
// channels k0 + 4j .. k0 + 4j + 3 of each of its rows (one texel), and the
// k-step kk hands channels k0 + 4kk .. + 3 of a row to every lane of the set
// with one shuffle. The four products of a k-step are added
// to the accumulator one by one, left to right, in input-channel order: the
// same sums as the other tails and the CPU reference, so the same bits where
// the device does not contract mul + add.

@group(0) @binding(0) var x: texture_2d<f32>;
@group(0) @binding(1) var w: texture_2d<f32>;

var<private> xl: array<vec4<f32>, 32>;
var<private> xrow: array<u32, 32>;

// Texel t of a flat texture: TEXELS_PER_ROW = 2048 texels per row.
fn at(t: u32) -> vec2<u32> {
    return vec2<u32>(t & 2047u, t >> 11u);
}

// One k-step: channels 4kk .. 4kk + 3 of this lane's texel of every row, times
// W rows wi, wi + cout4, wi + 2 cout4, wi + 3 cout4 (texel indices).
fn step(kk: u32, wi: u32, src: u32) {
    let w0 = textureLoad(w, at(wi), 0);
    let w1 = textureLoad(w, at(wi + p.cout4), 0);
    let w2 = textureLoad(w, at(wi + 2u * p.cout4), 0);
    let w3 = textureLoad(w, at(wi + 3u * p.cout4), 0);
    for (var r = 0u; r < ROWS; r++) {
        let v = subgroupShuffle(xl[r], src + kk);
        acc[r] = acc[r] + v.x * w0 + v.y * w1 + v.z * w2 + v.w * w3;
    }
}

fn tile(r0: u32, last: u32, col: u32, lane: u32) {
    let b = bias4(col);
    let cin4 = p.cin >> 2u;
    let j = lane & (COLS - 1u);
    let src = lane - j;
    for (var r = 0u; r < ROWS; r++) {
        acc[r] = b;
        xrow[r] = min(r0 + r, last) * cin4 + j;
    }
    // Texels (4 channels) per round: one per lane of a row set.
    let full = cin4 & ~(COLS - 1u);
    var wi = col;
    for (var q0 = 0u; q0 < full; q0 += COLS) {
        for (var r = 0u; r < ROWS; r++) {
            xl[r] = textureLoad(x, at(xrow[r] + q0), 0);
        }
        for (var kk = 0u; kk < COLS; kk++) {
            step(kk, wi, src);
            wi += 4u * p.cout4;
        }
    }
    let rem = cin4 - full;
    if (rem > 0u) {
        // The last lanes of a short round fetch the round's last texel (valid memory); never shuffled from.
        for (var r = 0u; r < ROWS; r++) {
            xl[r] = textureLoad(x, at(xrow[r] + full - j + min(j, rem - 1u)), 0);
        }
        for (var kk = 0u; kk < rem; kk++) {
            step(kk, wi, src);
            wi += 4u * p.cout4;
        }
    }
    for (var r = 0u; r < ROWS; r++) {
        acc[r] = act(acc[r]);
    }
}
