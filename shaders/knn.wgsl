// knn: the K nearest sources of each query, nearest first, ties to the lower index.
// A workgroup holds Q queries x S splits (WG = Q * S invocations). Invocation
// (q, s) scans the s-th contiguous slice of its cloud's sources, keeping a sorted
// private top-K (insertion with early reject against the current K-th distance);
// with S > 1 the S partial lists then meet in workgroup memory and every element
// finds its final rank by binary search in the other lists (ranks are unique:
// the order is (dist2, index) and indices are distinct).
//
// Loop iterations per invocation (Mesa 22.3 silently stops a shader after 65,535),
// worst case (every source inserted, each shifting the whole list):
//   L * (1 + ceil(K / 8)) + K + [S > 1] K * (1 + (S - 1) * 7),  L = ceil(ns / S),
// plus L + 2 * 64 for the histogram pass when K >= 24.
// The launcher picks S so this stays under 60,000 (ns = 16384, K = 64: S = 4, 38,336).
//
// This file is the shared body; the module is `knn_list.wgsl`, it, and one of
// two tails with the entry point `main` and the source loads: `knn_loads.wgsl`
// (each invocation loads every source) or `knn_subgroup.wgsl` (subgroups of 8:
// each lane loads one source of 8 and shuffles hand it to the others). Sources are visited in
// chunks of 8 in index order either way, so the results are the same.
// Dispatch is 2-D: x = blocks of Q queries of one cloud, y = the cloud.

struct Params {
    batch: u32,
    nq: u32,
    ns: u32,
    slice: u32,         // L, sources per split
}

override K: u32 = 16u;
override S: u32 = 1u;
override Q: u32 = 64u;

const NONE: u32 = 0xffffffffu;
// Sources are visited in index order (see knn_list.wgsl).
const INDEX_ORDER: bool = true;

@group(0) @binding(0) var<storage, read> query: array<f32>;
@group(0) @binding(1) var<storage, read> source: array<f32>;
@group(0) @binding(2) var<storage, read_write> idx: array<u32>;
@group(0) @binding(3) var<storage, read_write> dist2: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

// Distance histogram: bin = 2 * exponent + top mantissa bit of d, offset so
// that bin 0 ends at 1.5 * 2^-18 m² and bin 63 holds everything from 2^14 m²
// up (it never bounds: its upper edge is infinity).
const HIST_BINS: u32 = 64u;
const HIST_MIN_K: u32 = 24u; // keep in step with HIST_MIN_K in src/kernels/knn.rs
const BIN_OFFSET: i32 = 218; // 2 * (127 - 18)
var<private> hist: array<u32, 64>;

fn dist_bin(d: f32) -> u32 {
    return u32(clamp(i32(bitcast<u32>(d) >> 22u) - BIN_OFFSET, 0, i32(HIST_BINS) - 1));
}

// The smallest float above every distance in bin b (b < HIST_BINS - 1).
fn bin_upper_edge(b: u32) -> f32 {
    return bitcast<f32>(u32(i32(b) + BIN_OFFSET + 1) << 22u);
}

fn source_point(row: u32) -> vec3<f32> {
    let o = row * 3u;
    return vec3<f32>(source[o], source[o + 1u], source[o + 2u]);
}

// Sources per chunk: the subgroup size of knn_subgroup.wgsl.
const CHUNK: u32 = 8u;

// Partial lists of the workgroup, K entries per invocation (Q * S * K <= 2048: 16 KiB).
var<workgroup> sh_d: array<f32, 2048>;
var<workgroup> sh_i: array<u32, 2048>;

// Inserts source j at distance d if it beats `bound` and the current K-th entry `*worst`.
fn consider(d: f32, j: u32, bound: f32, worst: ptr<function, f32>) {
    // An equal distance never enters: every listed index is lower.
    // (Distances must be finite: coordinates below ~1e19.)
    if (d < bound && d < *worst) {
        insert(d, j);
        *worst = ld[K - 1u];
    }
}

// Entries of the sorted list starting at `start` that come before (d, i).
fn count_before(start: u32, d: f32, i: u32) -> u32 {
    var lo = 0u;
    var hi = K;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (before(sh_d[start + mid], sh_i[start + mid], d, i)) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// Invocation t of query block `block` of cloud `cloud` (t < Q * S; lane: its
// subgroup lane in knn_subgroup.wgsl, where the S slices of a subgroup's lanes agree).
fn knn(t: u32, block: u32, cloud: u32, lane: u32) {
    let ql = t % Q;
    let split = t / Q;
    let local_q = block * Q + ql;
    let valid = local_q < p.nq;
    let qg = cloud * p.nq + min(local_q, p.nq - 1u);
    list_clear();
    // Every invocation scans (past-the-end queries repeat the last one) so that
    // a subgroup's lanes stay together; only valid queries write.
    let qp = vec3<f32>(query[qg * 3u], query[qg * 3u + 1u], query[qg * 3u + 2u]);
    let first = split * p.slice;
    let end = min(first + p.slice, p.ns);
    let sbase = cloud * p.ns;
    // Pass 1: a histogram of the slice's distances (2 bins per octave)
    // gives a bound T below which the K nearest must lie. Pass 2 inserts
    // only sources under T: in random order most early sources would
    // otherwise enter the list and be pushed out again, and on SIMD
    // hardware one lane's insertion stalls its neighbours.
    // Measured on lavapipe: pays off from K = 24 up, costs at K = 16. With the
    // sweep insertion (K >= SWEEP_MIN_K) it cost before sources were shared by
    // shuffles (K = 64: 1.30 -> 1.19 s without); with them it pays (the whole
    // kitti pass 8 % faster with it).
    var bound = bitcast<f32>(0x7f800000u);
    if (K >= HIST_MIN_K) {
        for (var b = 0u; b < HIST_BINS; b++) {
            hist[b] = 0u;
        }
        for (var j0 = first; j0 < end; j0 += CHUNK) {
            load_chunk(sbase, j0, end, lane);
            let n = min(CHUNK, end - j0);
            for (var c = 0u; c < n; c++) {
                hist[dist_bin(dist2_between(qp, chunk_point(sbase, j0, c)))] += 1u;
            }
        }
        var count = 0u;
        for (var b = 0u; b < HIST_BINS - 1u; b++) {
            count += hist[b];
            if (count >= K) {
                bound = bin_upper_edge(b);
                break;
            }
        }
    }
    var worst = ld[K - 1u];
    for (var j0 = first; j0 < end; j0 += CHUNK) {
        load_chunk(sbase, j0, end, lane);
        let n = min(CHUNK, end - j0);
        for (var c = 0u; c < n; c++) {
            consider(dist2_between(qp, chunk_point(sbase, j0, c)), j0 + c, bound, &worst);
        }
    }
    let row = qg * K;
    if (S == 1u) {
        if (valid) {
            for (var r = 0u; r < K; r++) {
                idx[row + r] = li[r];
                dist2[row + r] = ld[r];
            }
        }
        return;
    }
    for (var r = 0u; r < K; r++) {
        sh_d[t * K + r] = ld[r];
        sh_i[t * K + r] = li[r];
    }
    workgroupBarrier();
    if (!valid) {
        return;
    }
    for (var r = 0u; r < K; r++) {
        let i = li[r];
        if (i == NONE) {
            break; // padding of a slice shorter than K: never among the K nearest
        }
        let d = ld[r];
        var rank = r;
        for (var o = 1u; o < S; o++) {
            let other = ql + ((split + o) % S) * Q;
            rank += count_before(other * K, d, i);
        }
        if (rank >= K) {
            break; // later entries of this list rank even lower
        }
        idx[row + rank] = i;
        dist2[row + rank] = d;
    }
}

