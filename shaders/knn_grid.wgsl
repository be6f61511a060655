// knn_grid: the same K nearest sources as knn.wgsl (exact, (dist2, index)
// order), found through a uniform grid over each cloud's sources instead of
// by scanning them all. Five entry points, launched in this order by
// src/kernels/knn_grid.rs (the module is `knn_list.wgsl` plus this file):
//   grid_bounds   one workgroup per cloud: the sources' bounding box gives
//                 the grid (origin, cell edge h, cells per axis, at most cmax
//                 cells), and the cloud's cell counts are zeroed;
//   grid_count    per source: its cell, and its rank in the cell from an
//                 atomic count (the order of a cell's sources is not fixed;
//                 nothing depends on it: lists are ordered by (dist2, index));
//   grid_scan     one workgroup per cloud: the first slot of every cell;
//   grid_scatter  per source: the source and its index into its cell's
//                 slots, so each cell is a contiguous run, and each row of
//                 cells (x fastest) too;
//   knn_grid      one query per subgroup of 8: the cells around the query's
//                 in rings of growing Chebyshev distance, each row of a ring
//                 one run of sources that the 8 lanes share out (lane l takes
//                 the slots j with j % 8 == l), each lane keeping a sorted list,
//                 ring after ring until K listed sources are nearer than every
//                 cell not yet searched (less a margin for the rounding of the
//                 cell assignment) or the rings cover the grid. At large K a
//                 first pass only counts the sources into distance bins with
//                 the same stopping rule, and a second pass over the same
//                 cells lists only those under the first bin edge with K below
//                 it (insertions are what costs on SIMD lanes), each lane
//                 sweeping only as much of its list as the most any lane
//                 counted there, and holding its candidates back (up to 8)
//                 until one lane's are full, so that one sweep of the SIMD
//                 lanes inserts for every lane with one waiting. The 8
//                 sorted lists are then merged by subgroup minima.
// Results do not depend on the grid: it only decides which sources are
// skipped, and only sources that cannot be in the list are.
// Non-finite coordinates cannot make it read out of range or loop without
// end: cells are clamped to the grid, and the rings end at the grid's edge.

struct Params {
    batch: u32,
    ns: u32,     // sources per cloud
    nq: u32,     // queries per cloud
    cmax: u32,   // cells per cloud the count and start buffers hold
    cells: u32,  // cells grid_bounds aims for
    k: u32,      // neighbours per query
}

// K: the lists' capacity (8, 16, 32 or 64: one pipeline per capacity, not
// per K); KQ: the neighbours wanted (params.k <= K). Entries past KQ are
// scratch: an insertion must beat the KQ-th.
override K: u32 = 16u;
var<private> KQ: u32;
override WG: u32;
const NONE: u32 = 0xffffffffu;
// Sources are visited cell by cell (see knn_list.wgsl).
const INDEX_ORDER: bool = false;
const LANES: u32 = 8u;
const GRID_WORDS: u32 = 8u; // origin xyz, h, cells x y z, largest |coordinate|
const MAX_CELLS_PER_AXIS: u32 = 1024u;

// +infinity (a function: WGSL constants cannot overflow).
fn inf() -> f32 {
    return bitcast<f32>(0x7f800000u);
}

struct Grid {
    origin: vec3<f32>,
    h: f32,
    dims: vec3<u32>,
    maxabs: f32,
}

fn grid_from(w: array<u32, 8>) -> Grid {
    return Grid(
        vec3<f32>(bitcast<f32>(w[0]), bitcast<f32>(w[1]), bitcast<f32>(w[2])),
        bitcast<f32>(w[3]),
        vec3<u32>(w[4], w[5], w[6]),
        bitcast<f32>(w[7])
    );
}

// The cell of a point: clamped to the grid whatever the coordinates (NaN included).
fn cell_of(g: Grid, v: vec3<f32>) -> vec3<u32> {
    let f = max((v - g.origin) / g.h, vec3<f32>(0.0));
    return min(vec3<u32>(f), g.dims - vec3<u32>(1u));
}

fn cell_id(g: Grid, c: vec3<u32>) -> u32 {
    return (c.z * g.dims.y + c.y) * g.dims.x + c.x;
}

fn max3(v: vec3<f32>) -> f32 {
    return max(v.x, max(v.y, v.z));
}

// ---- grid_bounds -------------------------------------------------------------

@group(0) @binding(0) var<storage, read> bounds_points: array<f32>;
@group(0) @binding(1) var<storage, read_write> bounds_grid: array<u32>;
@group(0) @binding(2) var<storage, read_write> bounds_counts: array<u32>;
@group(0) @binding(3) var<uniform> bounds_p: Params;

// Workgroup of 256 (the launcher's WG).
var<workgroup> red_lo: array<vec3<f32>, 256>;
var<workgroup> red_hi: array<vec3<f32>, 256>;

// No coordinate is infinite or NaN (by the bits: no compiler can fold it away).
fn finite(v: vec3<f32>) -> bool {
    let e = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    return all(e != vec3<u32>(0x7f800000u));
}

// Cells per axis for cell edge h over extents e (each 1..=MAX_CELLS_PER_AXIS).
fn dims_for(e: vec3<f32>, h: f32) -> vec3<u32> {
    return clamp(vec3<u32>(min(ceil(e / h), vec3<f32>(f32(MAX_CELLS_PER_AXIS)))), vec3<u32>(1u), vec3<u32>(MAX_CELLS_PER_AXIS));
}

fn write_grid(cloud: u32, lo: vec3<f32>, hi: vec3<f32>) {
    let ext = max(hi - lo, vec3<f32>(0.0));
    let maxabs = max(max3(abs(lo)), max3(abs(hi)));
    let widest = max3(ext);
    // Flat or single-point clouds: a thin axis still gets a positive extent.
    let e = max(ext, vec3<f32>(max(widest * 1e-3, max(maxabs * 1e-6, 1e-20))));
    // The edge of `cells` cubic cells over the box (log2: the volume may overflow).
    var h = exp2((log2(e.x) + log2(e.y) + log2(e.z) - log2(f32(bounds_p.cells))) / 3.0);
    var dims = vec3<u32>(1u);
    var ok = false;
    for (var i = 0u; i < 64u; i++) {
        dims = dims_for(e, h);
        if (h > 0.0 && h < inf() && dims.x * dims.y * dims.z <= bounds_p.cmax) {
            ok = true;
            break;
        }
        h *= 1.25;
    }
    if (!ok || !finite(lo) || !finite(hi)) {
        // Not finite: one cell, which the search covers at once (a full scan).
        dims = vec3<u32>(1u);
        h = 1.0;
    }
    let o = cloud * GRID_WORDS;
    bounds_grid[o] = bitcast<u32>(lo.x);
    bounds_grid[o + 1u] = bitcast<u32>(lo.y);
    bounds_grid[o + 2u] = bitcast<u32>(lo.z);
    bounds_grid[o + 3u] = bitcast<u32>(h);
    bounds_grid[o + 4u] = dims.x;
    bounds_grid[o + 5u] = dims.y;
    bounds_grid[o + 6u] = dims.z;
    bounds_grid[o + 7u] = bitcast<u32>(maxabs);
}

@compute @workgroup_size(WG)
fn grid_bounds(@builtin(local_invocation_index) t: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let cloud = wid.x;
    var lo = vec3<f32>(inf());
    var hi = vec3<f32>(-inf());
    for (var j = t; j < bounds_p.ns; j += WG) {
        let o = (cloud * bounds_p.ns + j) * 3u;
        let v = vec3<f32>(bounds_points[o], bounds_points[o + 1u], bounds_points[o + 2u]);
        lo = min(lo, v);
        hi = max(hi, v);
    }
    red_lo[t] = lo;
    red_hi[t] = hi;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        if (t < s) {
            red_lo[t] = min(red_lo[t], red_lo[t + s]);
            red_hi[t] = max(red_hi[t], red_hi[t + s]);
        }
        workgroupBarrier();
    }
    if (t == 0u) {
        write_grid(cloud, red_lo[0], red_hi[0]);
    }
    let base = cloud * bounds_p.cmax;
    for (var c = t; c < bounds_p.cmax; c += WG) {
        bounds_counts[base + c] = 0u;
    }
}

// ---- grid_count --------------------------------------------------------------

@group(0) @binding(0) var<storage, read> count_points: array<f32>;
@group(0) @binding(1) var<storage, read> count_grid: array<u32>;
@group(0) @binding(2) var<storage, read_write> count_cells: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> count_cellrank: array<u32>;
@group(0) @binding(4) var<uniform> count_p: Params;

// Dispatch: x = blocks of WG points, y = the cloud.
@compute @workgroup_size(WG)
fn grid_count(@builtin(local_invocation_index) t: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let cloud = wid.y;
    let n = count_p.ns;
    let j = wid.x * WG + t;
    if (j >= n) {
        return;
    }
    var w: array<u32, 8>;
    for (var i = 0u; i < GRID_WORDS; i++) {
        w[i] = count_grid[cloud * GRID_WORDS + i];
    }
    let g = grid_from(w);
    let o = (cloud * n + j) * 3u;
    let c = cell_id(g, cell_of(g, vec3<f32>(count_points[o], count_points[o + 1u], count_points[o + 2u])));
    let rank = atomicAdd(&count_cells[cloud * count_p.cmax + c], 1u);
    count_cellrank[(cloud * n + j) * 2u] = c;
    count_cellrank[(cloud * n + j) * 2u + 1u] = rank;
}

// ---- grid_scan ---------------------------------------------------------------

@group(0) @binding(0) var<storage, read> scan_grid: array<u32>;
@group(0) @binding(1) var<storage, read> scan_counts: array<u32>;
@group(0) @binding(2) var<storage, read_write> scan_starts: array<u32>;
@group(0) @binding(3) var<uniform> scan_p: Params;

var<workgroup> partial: array<u32, 256>;

// One workgroup per cloud (x) of WG = 256: starts[c] = counts[0] + .. + counts[c - 1]
// for c = 0..=cells (the last is the cloud's source count).
@compute @workgroup_size(WG)
fn grid_scan(@builtin(local_invocation_index) t: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let cloud = wid.x;
    var w: array<u32, 8>;
    for (var i = 0u; i < GRID_WORDS; i++) {
        w[i] = scan_grid[cloud * GRID_WORDS + i];
    }
    let d = grid_from(w).dims;
    let cells = d.x * d.y * d.z;
    let per = (cells + WG - 1u) / WG;
    let first = min(t * per, cells);
    let end = min(first + per, cells);
    let cbase = cloud * scan_p.cmax;
    var sum = 0u;
    for (var c = first; c < end; c++) {
        sum += scan_counts[cbase + c];
    }
    partial[t] = sum;
    workgroupBarrier();
    // Inclusive scan of the partial sums (Hillis-Steele).
    for (var s = 1u; s < WG; s <<= 1u) {
        let add = select(0u, partial[select(0u, t - s, t >= s)], t >= s);
        workgroupBarrier();
        partial[t] += add;
        workgroupBarrier();
    }
    var run = partial[t] - sum;
    let sbase = cloud * (scan_p.cmax + 1u);
    for (var c = first; c < end; c++) {
        scan_starts[sbase + c] = run;
        run += scan_counts[cbase + c];
    }
    if (t == WG - 1u) {
        scan_starts[sbase + cells] = partial[t];
    }
}

// ---- grid_scatter ------------------------------------------------------------

@group(0) @binding(0) var<storage, read> scatter_points: array<f32>;
@group(0) @binding(1) var<storage, read> scatter_starts: array<u32>;
@group(0) @binding(2) var<storage, read> scatter_cellrank: array<u32>;
@group(0) @binding(3) var<storage, read_write> scatter_sorted: array<vec4<u32>>;
@group(0) @binding(4) var<uniform> scatter_p: Params;

// Dispatch: x = blocks of WG points, y = the cloud. Coordinates travel as bits.
@compute @workgroup_size(WG)
fn grid_scatter(@builtin(local_invocation_index) t: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let cloud = wid.y;
    let n = scatter_p.ns;
    let j = wid.x * WG + t;
    if (j >= n) {
        return;
    }
    let row = cloud * n + j;
    let c = scatter_cellrank[row * 2u];
    // Clamped: a slot stays inside this cloud's run even for a count that went wrong.
    let slot = min(scatter_starts[cloud * (scatter_p.cmax + 1u) + c] + scatter_cellrank[row * 2u + 1u], n - 1u);
    let o = row * 3u;
    scatter_sorted[cloud * n + slot] =
        vec4<u32>(bitcast<u32>(scatter_points[o]), bitcast<u32>(scatter_points[o + 1u]), bitcast<u32>(scatter_points[o + 2u]), j);
}

// ---- knn_grid ----------------------------------------------------------------

@group(0) @binding(0) var<storage, read> knn_grid_words: array<u32>;
@group(0) @binding(1) var<storage, read> knn_starts: array<u32>;
@group(0) @binding(2) var<storage, read> knn_sources: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read> knn_query: array<f32>;
@group(0) @binding(4) var<storage, read_write> idx: array<u32>;
@group(0) @binding(5) var<storage, read_write> dist2: array<f32>;
@group(0) @binding(6) var<uniform> knn_p: Params;

var<private> qp: vec3<f32>;
var<private> worst_d: f32;
var<private> worst_i: u32;

// Distance bins of the first pass: cumulative counts of this lane's sources
// nearer than edge b, b = 0..24, at 3 edges per octave from h / 8 to 25 h.
const BINS: u32 = 24u;
var<private> edge2: array<vec4<f32>, 6>;
var<private> below: array<vec4<u32>, 6>;
// The second pass lists only sources nearer than this (squared).
var<private> threshold: f32;

fn set_edges(h: f32) {
    for (var v = 0u; v < BINS / 4u; v++) {
        let b = vec4<f32>(f32(v * 4u), f32(v * 4u + 1u), f32(v * 4u + 2u), f32(v * 4u + 3u));
        let r = h * exp2((b - 9.0) / 3.0);
        edge2[v] = r * r;
        below[v] = vec4<u32>(0u);
    }
}

// Sources of the whole subgroup nearer than edge b.
fn count_below(b: u32) -> u32 {
    return subgroupAdd(below[b / 4u][b % 4u]);
}

// This lane's share of the sources in slots [a, e) of the cloud's sorted
// sources (the slots j with j % 8 == lane, so a source has the same lane in
// both passes, whatever runs the block is cut into): counted into the bins
// (first pass) or listed when nearer than the threshold (second pass).
fn scan_run(sbase: u32, a: u32, e: u32, lane: u32, counting: bool) {
    for (var j = a + ((lane - a) & (LANES - 1u)); j < e; j += LANES) {
        let v = knn_sources[sbase + j];
        let d = dist2_between(qp, vec3<f32>(bitcast<f32>(v.x), bitcast<f32>(v.y), bitcast<f32>(v.z)));
        if (counting) {
            let dv = vec4<f32>(d);
            below[0] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[0]);
            below[1] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[1]);
            below[2] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[2]);
            below[3] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[3]);
            below[4] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[4]);
            below[5] += select(vec4<u32>(0u), vec4<u32>(1u), dv < edge2[5]);
        } else {
            let candidate = d < threshold && before(d, v.w, worst_d, worst_i);
            if (COUNT_FIRST) {
                // Buffered: a lane's candidates wait in `pending` until some
                // lane has PENDING of them; then every lane with one inserts
                // its oldest, so one sweep of the SIMD lanes serves several.
                if (candidate) {
                    push_pending(d, v.w);
                }
                if (subgroupAny(n_pending == PENDING)) {
                    insert_pending();
                }
            } else if (candidate) {
                list(d, v.w);
            }
        }
    }
}

// Insert (d, j), known to come before this lane's K-th entry, and update the K-th.
fn list(d: f32, j: u32) {
    insert(d, j);
    worst_d = ld[KQ - 1u];
    worst_i = li[KQ - 1u];
}

// The second pass's candidates not yet inserted, oldest first: slot s of
// the 8 is component s % 4 of pend_d0 (s < 4) or pend_d1; registers, not an
// array, so no lane indexes memory by its own count.
const PENDING: u32 = 8u;
var<private> n_pending: u32;
var<private> pend_d0: vec4<f32>;
var<private> pend_d1: vec4<f32>;
var<private> pend_i0: vec4<u32>;
var<private> pend_i1: vec4<u32>;

fn push_pending(d: f32, j: u32) {
    let n = vec4<u32>(n_pending);
    let at0 = n == vec4<u32>(0u, 1u, 2u, 3u);
    let at1 = n == vec4<u32>(4u, 5u, 6u, 7u);
    pend_d0 = select(pend_d0, vec4<f32>(d), at0);
    pend_i0 = select(pend_i0, vec4<u32>(j), at0);
    pend_d1 = select(pend_d1, vec4<f32>(d), at1);
    pend_i1 = select(pend_i1, vec4<u32>(j), at1);
    n_pending += 1u;
}

// Lanes with a pending candidate insert their oldest (if it still beats
// their K-th: the list may have filled since it was found).
fn insert_pending() {
    if (n_pending > 0u) {
        if (before(pend_d0.x, pend_i0.x, worst_d, worst_i)) {
            list(pend_d0.x, pend_i0.x);
        }
        pend_d0 = vec4<f32>(pend_d0.yzw, pend_d1.x);
        pend_i0 = vec4<u32>(pend_i0.yzw, pend_i1.x);
        pend_d1 = vec4<f32>(pend_d1.yzw, 0.0);
        pend_i1 = vec4<u32>(pend_i1.yzw, 0u);
        n_pending -= 1u;
    }
}

// Lower end of a ring's block on one axis: a - r, not below 0.
fn sub_sat(a: u32, r: u32) -> u32 {
    return select(0u, a - r, a >= r);
}

// The cells of block [lo, hi] not in block [plo, phi] (which it contains; nothing excluded when `inner` is false).
fn scan_shell(g: Grid, sbase: u32, cbase: u32, lo: vec3<u32>, hi: vec3<u32>, plo: vec3<u32>, phi: vec3<u32>, inner: bool, lane: u32, counting: bool) {
    for (var z = lo.z; z <= hi.z; z++) {
        for (var y = lo.y; y <= hi.y; y++) {
            let row = (z * g.dims.y + y) * g.dims.x;
            let through = inner && z >= plo.z && z <= phi.z && y >= plo.y && y <= phi.y;
            if (!through) {
                scan_run(sbase, knn_starts[cbase + row + lo.x], knn_starts[cbase + row + hi.x + 1u], lane, counting);
            } else {
                if (plo.x > lo.x) {
                    scan_run(sbase, knn_starts[cbase + row + lo.x], knn_starts[cbase + row + plo.x], lane, counting);
                }
                if (hi.x > phi.x) {
                    scan_run(sbase, knn_starts[cbase + row + phi.x + 1u], knn_starts[cbase + row + hi.x + 1u], lane, counting);
                }
            }
        }
    }
}

// Distance from the query to the nearest cell outside block [lo, hi] (inf
// when the block covers the grid), less the rounding margin, not below 0.
fn outside_bound(g: Grid, lo: vec3<u32>, hi: vec3<u32>) -> f32 {
    var b = inf();
    let lo_edge = g.origin + vec3<f32>(lo) * g.h;
    let hi_edge = g.origin + vec3<f32>(hi + vec3<u32>(1u)) * g.h;
    for (var a = 0u; a < 3u; a++) {
        if (lo[a] > 0u) {
            b = min(b, qp[a] - lo_edge[a]);
        }
        if (hi[a] + 1u < g.dims[a]) {
            b = min(b, hi_edge[a] - qp[a]);
        }
    }
    // Cell assignment and edges are rounded f32: allow for a few ulps of every coordinate involved.
    let margin = 1e-3 * g.h + 4e-6 * (g.maxabs + max3(abs(qp)));
    return max(b - margin, 0.0);
}

// Entries of this lane's list nearer than d (the list is sorted).
fn listed_below(d: f32) -> u32 {
    var n = 0u;
    while (n < KQ && ld[n] < d) {
        n++;
    }
    return n;
}

// Count before listing (see knn_grid): fewer insertions for more loads, which
// pays at large K (kitti layer 0, K = 64) and not at K = 32 (ft3d layer 0).
override COUNT_FIRST: bool = false;

// Dispatch: x = blocks of WG / 8 queries (one per subgroup), y = the cloud.
@compute @workgroup_size(WG)
fn knn_grid(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(subgroup_id) sg: u32,
    @builtin(num_subgroups) nsg: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let cloud = wid.y;
    let nq = knn_p.nq;
    KQ = knn_p.k;
    let qi = wid.x * nsg + sg;
    // Past-the-end subgroups search for the last query again; they write nothing.
    let o = (cloud * nq + min(qi, nq - 1u)) * 3u;
    qp = vec3<f32>(knn_query[o], knn_query[o + 1u], knn_query[o + 2u]);
    var w: array<u32, 8>;
    for (var k = 0u; k < GRID_WORDS; k++) {
        w[k] = knn_grid_words[cloud * GRID_WORDS + k];
    }
    let g = grid_from(w);
    let cq = cell_of(g, qp);
    list_clear();
    worst_d = inf();
    worst_i = NONE;
    let sbase = cloud * knn_p.ns;
    let cbase = cloud * (knn_p.cmax + 1u);
    let top = g.dims - vec3<u32>(1u);
    set_edges(g.h);
    // COUNT_FIRST: a first pass only counts, ring after ring, until K sources
    // are nearer than every unsearched cell (counted in whole bins below that
    // distance: a bin that straddles it waits for the next ring). Else one
    // pass lists as it goes, until K listed sources are nearer than every
    // unsearched cell. Either way it stops when the rings cover the grid.
    threshold = inf();
    var plo = cq;
    var phi = cq;
    var lo = cq;
    var hi = cq;
    // Every ring grows the block by one cell on each side not yet at the
    // grid's edge, so the loop ends after at most MAX_CELLS_PER_AXIS rings.
    for (var r = 0u; r <= MAX_CELLS_PER_AXIS; r++) {
        lo = vec3<u32>(sub_sat(cq.x, r), sub_sat(cq.y, r), sub_sat(cq.z, r));
        hi = min(cq + vec3<u32>(r), top);
        scan_shell(g, sbase, cbase, lo, hi, plo, phi, r > 0u, lane, COUNT_FIRST);
        plo = lo;
        phi = hi;
        if (all(lo == vec3<u32>(0u)) && all(hi == top)) {
            break;
        }
        let bound = outside_bound(g, lo, hi);
        if (COUNT_FIRST) {
            // The last bin edge at or below the unsearched cells' distance.
            var b = BINS;
            while (b > 0u && edge2[(b - 1u) / 4u][(b - 1u) % 4u] > bound * bound) {
                b--;
            }
            if (b > 0u && count_below(b - 1u) >= KQ) {
                break;
            }
        } else if (subgroupAdd(listed_below(bound * bound)) >= KQ) {
            break;
        }
    }
    if (COUNT_FIRST) {
        // The K nearest are nearer than the first bin edge with K sources
        // below it (all in the block searched), or anywhere when no bin has K.
        for (var b = 0u; b < BINS; b++) {
            if (count_below(b) >= KQ) {
                threshold = edge2[b / 4u][b % 4u];
                // No lane lists more than its count under the threshold (the
                // same sources and distances as the count): the insertions
                // need only sweep that far (a quarter of K = 64 on LiDAR).
                let most = subgroupMax(below[b / 4u][b % 4u]);
                sweep_end = min((most + 7u) & ~7u, K);
                break;
            }
        }
        // Second pass: the block again, listing only sources under the threshold.
        n_pending = 0u;
        scan_shell(g, sbase, cbase, lo, hi, lo, hi, false, lane, false);
        while (subgroupAny(n_pending > 0u)) {
            insert_pending();
        }
    }
    // Merge the 8 sorted lists: K rounds of the smallest head by (dist2, index).
    var head = 0u;
    let row = (cloud * nq + min(qi, nq - 1u)) * KQ;
    for (var r = 0u; r < KQ; r++) {
        let hd = ld[min(head, KQ - 1u)];
        let hi = li[min(head, KQ - 1u)];
        let d = select(inf(), hd, head < KQ);
        let i = select(NONE, hi, head < KQ);
        let md = subgroupMin(d);
        let mi = subgroupMin(select(NONE, i, d == md));
        if (d == md && i == mi) {
            head++;
        }
        if (lane == 0u && qi < nq) {
            idx[row + r] = mi;
            dist2[row + r] = md;
        }
    }
}
