// matmul_tiles: the entry points of the subgroup tails (`matmul_subgroup.wgsl`,
// `matmul_texture.wgsl`), which each define `tile(r0, last, col, lane)`: acc[r]
// = act(bias + x[row r] . W[:, col]) for rows r0.. (clamped to `last`).
//
// A subgroup owns a tile of SETS * ROWS rows x COLS vec4 columns (SETS = 8 /
// COLS): lane l computes vec4 column (tile * COLS + l % COLS) of the ROWS rows
// of row set l / COLS. COLS is 8 but where the layer is narrower (cout4 = 4 at
// 16 channels: 2 sets of 4 lanes), so that no lane repeats another's column;
// matmul_maxpool always has COLS = 8. Only whole subgroups return early (a
// tile past the last row: the second half of a workgroup at 64 rows, where it
// would recompute the last row 192 times); no lane leaves its subgroup, as a
// shuffle needs all of them, and no workgroup barrier is used. Columns past
// cout4 read column cout4 - 1 and rows past the end of a tile read the last
// row (valid memory); their results are never stored. Dispatch is 2-D, x =
// row tiles (matmul) or groups (matmul_maxpool) per workgroup of WG / 8
// subgroups, y = column tiles, so no index needs a runtime division.

// Rows per tile (matmul) or per chunk of a group (matmul_maxpool): at most
// 16 (matmul_subgroup.wgsl's arrays) or 32 (matmul_texture.wgsl's).
override ROWS: u32 = 16u;
const LANES: u32 = 8u;
// Lanes per row set (a power of two up to 8) and row sets per subgroup tile.
override COLS: u32 = 8u;
override SETS: u32 = 8u / COLS;

var<private> acc: array<vec4<f32>, 32>;

// Where an invocation is: its workgroup, its subgroup in it and its lane.
struct Place {
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_id) sg: u32,
    @builtin(num_subgroups) nsg: u32,
    @builtin(subgroup_invocation_id) lane: u32,
}

@compute @workgroup_size(WG)
fn main(at: Place) {
    let lane = at.lane;
    let tile_r0 = (at.wid.x * at.nsg + at.sg) * SETS * ROWS;
    if (tile_r0 >= p.rows) {
        return;
    }
    let r0 = tile_r0 + (lane / COLS) * ROWS;
    let c = at.wid.y * COLS + (lane & (COLS - 1u));
    let col = min(c, p.cout4 - 1u);
    tile(min(r0, p.rows - 1u), p.rows - 1u, col, lane);
    if (c < p.cout4) {
        for (var r = 0u; r < ROWS; r++) {
            if (r0 + r < p.rows) {
                store4(r0 + r, c, acc[r]);
            }
        }
    }
}

// Groups per subgroup tile (matmul_maxpool): where a group is shorter than a
// tile, a tile holds GROUPS_PER_TILE whole groups (ROWS = GROUPS_PER_TILE * k,
// set by the launcher), so W's fetches feed ROWS rows, not k; else 1, and a
// group is cut into chunks of ROWS rows.
override GROUPS_PER_TILE: u32 = 1u;

@compute @workgroup_size(WG)
fn matmul_maxpool(at: Place) {
    let lane = at.lane;
    let c = at.wid.y * LANES + lane;
    let col = min(c, p.cout4 - 1u);
    if (GROUPS_PER_TILE > 1u) {
        // Groups g0 .. g0 + GROUPS_PER_TILE - 1: rows past the end repeat the
        // last row (valid memory); the groups they fall in are not stored.
        let g0 = (at.wid.x * at.nsg + at.sg) * GROUPS_PER_TILE;
        if (g0 >= p.groups) {
            return;
        }
        let k = ROWS / GROUPS_PER_TILE;
        tile(min(g0 * k, p.rows - 1u), p.rows - 1u, col, lane);
        for (var j = 0u; j < GROUPS_PER_TILE; j++) {
            var m = vec4<f32>(bitcast<f32>(0xff800000u));
            for (var r = 0u; r < k; r++) {
                m = max(m, acc[j * k + r]);
            }
            if (g0 + j < p.groups && c < p.cout4) {
                store4(g0 + j, c, m);
            }
        }
    } else {
        let g = at.wid.x * at.nsg + at.sg;
        if (g >= p.groups) {
            return;
        }
        let first = g * p.k;
        let last = first + p.k - 1u;
        var m = vec4<f32>(bitcast<f32>(0xff800000u));
        // Chunks of ROWS rows; a short last chunk repeats the group's last row,
        // which leaves the maximum unchanged.
        for (var j = 0u; j < p.k; j += ROWS) {
            tile(first + j, last, col, lane);
            for (var r = 0u; r < ROWS; r++) {
                m = max(m, acc[r]);
            }
        }
        if (c < p.cout4) {
            store4(g, c, m);
        }
    }
}
