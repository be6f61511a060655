//! `knn` through a uniform grid of the sources: the same lists as the
//! brute-force kernel ([`super::knn`]), for devices with subgroups of 8
//! (lavapipe), where it is launched by [`super::knn::knn`] for clouds large
//! enough to pay for building the grid.
//!
//! Five launches per call (`shaders/knn_grid.wgsl` says what each does):
//! the grid from the sources' bounding box, the sources counted into cells,
//! a prefix scan, the sources scattered into cell order, then the search,
//! one query per subgroup of 8, ring by ring around its cell. Working
//! buffers are the device's scratch buffers (shared by every knn launch,
//! sized for the largest).
//!
//! Exactness does not rest on the grid: it only lets the search skip
//! sources farther than the K-th found (with a margin for the rounding of
//! the cell assignment); ties still go to the lower index because the lists
//! are ordered by (dist2, index). `tests/kernels/knn.rs` runs every case on
//! both kernels and requires the same bits.

use wgpu::Buffer;

use super::knn::KnnShape;
use crate::gpu::{Binding, Gpu, Launch, ShaderEntry, Step};
use crate::Result;

/// The sorted-list code, then the grid's five entry points.
pub const SHADER: &str = concat!(include_str!("../../shaders/knn_list.wgsl"), include_str!("../../shaders/knn_grid.wgsl"));

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&BOUNDS, &COUNT, &SCAN, &SCATTER, &SEARCH];

/// The subgroup size the search is written for (its chunk of sources).
pub const SUBGROUP_LANES: u32 = 8;
/// Cells the grid aims for: one per source over the bounding box, which on
/// the surfaces LiDAR sees leaves about 12 sources per occupied cell (KITTI,
/// 8,192 points; 0.5 to 4 cells per source measured within 10 % of it).
const CELLS_PER_SOURCE: u32 = 1;
/// From this K up the search counts before it lists (`COUNT_FIRST` in the
/// shader): kitti layer 0 (K = 64) 0.5-0.7x the time, ft3d layer 0 (K = 32) 1.1-1.2x.
const COUNT_FIRST_MIN_K: u32 = 48;
/// Workgroup of the per-cloud reductions (the shader's workgroup arrays).
const REDUCE_WG: u32 = 256;
/// Workgroup of the per-point and search launches.
const POINT_WG: u32 = 64;
/// 32-bit words of one cloud's grid description.
const GRID_WORDS: u64 = 8;

crate::params_struct!(Params { batch, ns, nq, cmax, cells, k });

const fn entry(name: &'static str, bindings: &'static [Binding], workgroup: u32) -> ShaderEntry {
    ShaderEntry { shader: "knn_grid", source: SHADER, entry: name, bindings, params: Params::LAYOUT, workgroup: Some(workgroup), trusted: false }
}

/// Each cloud's bounding box and grid size.
pub const BOUNDS: ShaderEntry = entry(
    "grid_bounds",
    &[Binding::read("bounds_points"), Binding::write("bounds_grid"), Binding::write("bounds_counts")],
    REDUCE_WG,
);
/// Sources counted into cells (and each source's rank in its cell).
pub const COUNT: ShaderEntry = entry(
    "grid_count",
    &[Binding::read("count_points"), Binding::read("count_grid"), Binding::write("count_cells"), Binding::write("count_cellrank")],
    POINT_WG,
);
/// Prefix scan of the cell counts: each cell's first sorted row.
pub const SCAN: ShaderEntry =
    entry("grid_scan", &[Binding::read("scan_grid"), Binding::read("scan_counts"), Binding::write("scan_starts")], REDUCE_WG);
/// Sources written in cell order.
pub const SCATTER: ShaderEntry = entry(
    "grid_scatter",
    &[
        Binding::read("scatter_points"),
        Binding::read("scatter_starts"),
        Binding::read("scatter_cellrank"),
        Binding::write("scatter_sorted"),
    ],
    POINT_WG,
);
/// The K-nearest search, ring by ring around each query's cell.
pub const SEARCH: ShaderEntry = entry(
    "knn_grid",
    &[
        Binding::read("knn_grid_words"),
        Binding::read("knn_starts"),
        Binding::read("knn_sources"),
        Binding::read("knn_query"),
        Binding::write("idx"),
        Binding::write("dist2"),
    ],
    POINT_WG,
);

/// Whether `gpu` runs the grid search: subgroups of 8, and no silent loop
/// cut (a search over a dense cell could pass 65,535 iterations).
pub fn available(gpu: &Gpu) -> bool {
    gpu.subgroup_size == Some(SUBGROUP_LANES) && gpu.long_loops()
}

/// Cells per cloud the count and start buffers hold for `ns` sources.
fn max_cells(ns: u32) -> u32 {
    2 * target_cells(ns) + 64
}

fn target_cells(ns: u32) -> u32 {
    ns * CELLS_PER_SOURCE
}

/// The search's list length for K neighbours: a power of two from 8, so that
/// few pipelines serve every K (each takes lavapipe about 0.1 s to compile).
fn list_capacity(k: u32) -> u32 {
    k.next_power_of_two().max(8)
}

/// Whether the launches fit the device's dispatch limits (else the brute-force kernel runs).
pub fn fits(gpu: &Gpu, s: KnnShape) -> bool {
    let most = s.ns.div_ceil(POINT_WG).max(s.nq.div_ceil(POINT_WG / SUBGROUP_LANES));
    most <= gpu.limits.max_compute_workgroups_per_dimension && s.batch <= gpu.limits.max_compute_workgroups_per_dimension
}

/// The device-wide working buffers of a grid search for `s` (shared by every
/// knn launch, grown where an earlier shape's were smaller): the grid, cell
/// counts, cell starts, each source's cell and rank, the sorted sources.
pub fn scratch(gpu: &Gpu, s: KnnShape) -> Result<[Buffer; 5]> {
    let (b, ns, c) = (s.batch as u64, s.ns as u64, max_cells(s.ns) as u64);
    Ok([
        gpu.scratch("knn.grid", b * GRID_WORDS * 4)?,
        gpu.scratch("knn.counts", b * c * 4)?,
        gpu.scratch("knn.starts", b * (c + 1) * 4)?,
        gpu.scratch("knn.cells", b * ns * 8)?,
        gpu.scratch("knn.sources", b * ns * 16)?,
    ])
}

/// The launches of one grid kNN: `query [b][nq][3]`, `source [b][ns][3]` →
/// `idx`, `dist2 [b][nq][k]` (the caller, [`super::knn::knn`], has checked K
/// against ns and the maximum).
pub fn knn_grid(gpu: &Gpu, s: KnnShape, query: &Buffer, source: &Buffer, idx: &Buffer, dist2: &Buffer) -> Result<Vec<Step>> {
    let (b, nq, ns, k) = (s.batch as u64, s.nq as u64, s.ns as u64, s.k as u64);
    let cmax = max_cells(s.ns);
    let c = cmax as u64;
    let [grid, counts, starts, cells, sorted] = scratch(gpu, s)?;
    let params = Params { batch: s.batch, ns: s.ns, nq: s.nq, cmax, cells: target_cells(s.ns), k: s.k };
    let per_source = [s.ns.div_ceil(POINT_WG), s.batch, 1];
    let queries_per_group = POINT_WG / SUBGROUP_LANES;
    Ok(vec![
        Launch::new(gpu, &BOUNDS, "knn")
            .bind(source, b * ns * 3)
            .bind(&grid, b * GRID_WORDS)
            .bind(&counts, b * c)
            .params(&params)
            .workgroups([s.batch, 1, 1])?,
        Launch::new(gpu, &COUNT, "knn")
            .bind(source, b * ns * 3)
            .bind(&grid, b * GRID_WORDS)
            .bind(&counts, b * c)
            .bind(&cells, b * ns * 2)
            .params(&params)
            .workgroups(per_source)?,
        Launch::new(gpu, &SCAN, "knn")
            .bind(&grid, b * GRID_WORDS)
            .bind(&counts, b * c)
            .bind(&starts, b * (c + 1))
            .params(&params)
            .workgroups([s.batch, 1, 1])?,
        Launch::new(gpu, &SCATTER, "knn")
            .bind(source, b * ns * 3)
            .bind(&starts, b * (c + 1))
            .bind(&cells, b * ns * 2)
            .bind(&sorted, b * ns * 4)
            .params(&params)
            .workgroups(per_source)?,
        Launch::new(gpu, &SEARCH, "knn")
            .bind(&grid, b * GRID_WORDS)
            .bind(&starts, b * (c + 1))
            .bind(&sorted, b * ns * 4)
            .bind(query, b * nq * 3)
            .bind(idx, b * nq * k)
            .bind(dist2, b * nq * k)
            .constant("K", list_capacity(s.k) as f64)
            // Lanes insert their own sources at their own ranks: the branch-free
            // sweep at every K (ft3d layer 0, K = 32: 80 -> 22 ms against shifting).
            .constant("SWEEP_MIN_K", 0.0)
            .constant("COUNT_FIRST", (s.k >= COUNT_FIRST_MIN_K) as u32 as f64)
            .params(&params)
            .workgroups([s.nq.div_ceil(queries_per_group), s.batch, 1])?,
    ])
}
