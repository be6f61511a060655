// knn_list: the sorted private top-K list of one query, shared by `knn.wgsl`
// (sources visited in index order) and `knn_grid.wgsl` (sources visited cell
// by cell, in no fixed order). Entries are ordered by (dist2, index), so the
// list does not depend on the visiting order. The module defines `K` (an
// override, at most 64), `NONE` and `INDEX_ORDER` (whether sources arrive in
// index order).

var<private> ld: array<f32, 64>;
var<private> li: array<u32, 64>;
// From this K up insertions sweep the whole list (see insert_sweep).
override SWEEP_MIN_K: u32 = 48u;
// The sweep's end (a multiple of 8, at most K): K unless a kernel knows that
// no invocation will list more entries than a smaller bound (knn_grid's second
// pass), and entries from there on are never needed.
var<private> sweep_end: u32;

// (da, ia) comes before (db, ib): nearer, or as near with a lower index.
fn before(da: f32, ia: u32, db: f32, ib: u32) -> bool {
    return da < db || (da == db && ia < ib);
}

// (d, j) comes before listed entry (od, oi). Where sources are visited in
// index order (INDEX_ORDER, set by the module) j exceeds every listed index,
// and the distance alone decides (cheaper in the insertion's inner steps).
fn ahead_of(d: f32, j: u32, od: f32, oi: u32) -> bool {
    if (INDEX_ORDER) {
        return d < od;
    }
    return before(d, j, od, oi);
}

// Squared distance, in the fixed order every kernel uses (src/kernels/mod.rs: dist2).
fn dist2_between(qp: vec3<f32>, sp: vec3<f32>) -> f32 {
    let dx = sp.x - qp.x;
    let dy = sp.y - qp.y;
    let dz = sp.z - qp.z;
    return dx * dx + dy * dy + dz * dz;
}

fn list_clear() {
    sweep_end = K;
    for (var r = 0u; r < K; r++) {
        ld[r] = bitcast<f32>(0x7f800000u);
        li[r] = NONE;
    }
}

// One step of the insertion: moves the entry above `*pos` down if (d, j) comes before it.
fn shift_down(pos: ptr<function, u32>, d: f32, j: u32) -> bool {
    let q = *pos;
    if (q == 0u || !ahead_of(d, j, ld[q - 1u], li[q - 1u])) {
        return false;
    }
    ld[q] = ld[q - 1u];
    li[q] = li[q - 1u];
    *pos = q - 1u;
    return true;
}

// Insert by shifting from the bottom (K < SWEEP_MIN_K): at most ceil(K / 8) loop iterations.
fn insert_shift(d: f32, j: u32) {
    var pos = K - 1u;
    loop {
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
        if (!shift_down(&pos, d, j)) { break; }
    }
    ld[pos] = d;
    li[pos] = j;
}

// One step of the sweep insertion at a position `r` that is the same for every
// invocation: entries before the new one stay, the new one lands at the first
// entry it beats, and every later entry moves down one (carried in `cd`, `ci`).
// Branch-free with a uniform index, so SIMD lanes need no gathers or masking.
fn place(r: u32, cd: ptr<function, f32>, ci: ptr<function, u32>, placed: ptr<function, bool>) {
    let od = ld[r];
    let oi = li[r];
    let take = *placed || ahead_of(*cd, *ci, od, oi);
    ld[r] = select(od, *cd, take);
    li[r] = select(oi, *ci, take);
    *cd = select(*cd, od, take);
    *ci = select(*ci, oi, take);
    *placed = take;
}

// Insert by sweeping the list in blocks of 8 up to sweep_end (entries from KQ
// on are scratch). Always K steps, but uniform ones: on lavapipe
// this beats the divergent shift at K = 64 (16384 x 16384: 2.9 -> 1.3 s) and
// loses at K = 32 (2048 x 8192: 143 -> 220 ms) and K = 16.
fn insert_sweep(d: f32, j: u32) {
    var cd = d;
    var ci = j;
    var placed = false;
    for (var r = 0u; r < sweep_end; r += 8u) {
        place(r, &cd, &ci, &placed);
        place(r + 1u, &cd, &ci, &placed);
        place(r + 2u, &cd, &ci, &placed);
        place(r + 3u, &cd, &ci, &placed);
        place(r + 4u, &cd, &ci, &placed);
        place(r + 5u, &cd, &ci, &placed);
        place(r + 6u, &cd, &ci, &placed);
        place(r + 7u, &cd, &ci, &placed);
    }
}

// Insert (d, j), known to come before the current K-th entry.
fn insert(d: f32, j: u32) {
    if (K >= SWEEP_MIN_K) {
        insert_sweep(d, j);
    } else {
        insert_shift(d, j);
    }
}
