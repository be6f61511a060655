//! `knn`: the K nearest source points of each query, batched over clouds.
//!
//! `query [b][nq][3]`, `source [b][ns][3]` → `idx [b][nq][k]` (local to batch
//! b) and `dist2 [b][nq][k]`, nearest first, ties to the lower index.
//! `k <= ns` is required (fewer sources than K is an error, not padding).
//!
//! GPU: through a grid of the sources ([`super::knn_grid`]) where the device
//! runs it and the cloud is large enough; else brute force: each query's
//! sources are split over `S` invocations
//! (chosen by [`knn_splits`]) whose sorted partial top-K lists are merged in
//! workgroup memory. `S` keeps every invocation under Mesa 22.3's silent cut
//! at 65,535 loop iterations even in the worst case (every source inserted).

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The shared body, then the tail with the entry point and the source loads.
pub const SHADER: &str = concat!(
    include_str!("../../shaders/knn_list.wgsl"),
    include_str!("../../shaders/knn.wgsl"),
    include_str!("../../shaders/knn_loads.wgsl")
);
/// The same with sources shared by subgroup shuffles ([`SUBGROUP_LANES`] lanes).
pub const SUBGROUP_SHADER: &str = concat!(
    include_str!("../../shaders/knn_list.wgsl"),
    include_str!("../../shaders/knn.wgsl"),
    include_str!("../../shaders/knn_subgroup.wgsl")
);
/// The subgroup size `knn_subgroup.wgsl` is written for (its chunk of sources).
pub const SUBGROUP_LANES: u32 = 8;

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY, &SUBGROUP_ENTRY];

const BINDINGS: &[Binding] =
    &[Binding::read("query"), Binding::read("source"), Binding::write("idx"), Binding::write("dist2")];

/// The workgroup size is the override expression `Q * S` in the shader.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "knn",
    source: SHADER,
    entry: "main",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: None,
    trusted: false,
};

/// The same entry with sources shared by subgroup shuffles ([`SUBGROUP_SHADER`]).
pub const SUBGROUP_ENTRY: ShaderEntry =
    ShaderEntry { shader: "knn_subgroup", source: SUBGROUP_SHADER, entry: "main", bindings: BINDINGS, params: Params::LAYOUT, workgroup: None, trusted: false };

/// Largest K the kernel keeps (its private list length).
pub const KNN_MAX_K: u32 = 64;
/// Entries of workgroup memory for partial lists (16 KiB of distance + index).
const SHARED_ENTRIES: u32 = 2048;
/// Budget of loop iterations per invocation, below Mesa 22.3's 65,535.
const LOOP_BUDGET: u64 = 60_000;
/// From this K up the shader bounds its insertions by a distance histogram pass.
const HIST_MIN_K: u32 = 24;

/// Sizes of one [`knn`] call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KnnShape {
    /// Clouds.
    pub batch: u32,
    /// Queries per cloud.
    pub nq: u32,
    /// Sources per cloud.
    pub ns: u32,
    /// Neighbours per query (at most [`KNN_MAX_K`] and `ns`).
    pub k: u32,
}

crate::params_struct!(Params { batch, nq, ns, slice });

/// Worst-case loop iterations of one invocation with `splits` slices (see shaders/knn.wgsl).
pub fn knn_loop_bound(ns: u32, k: u32, splits: u32) -> u64 {
    let (ns, k, s) = (ns as u64, k as u64, splits as u64);
    let slice = ns.div_ceil(s);
    let merge = if s > 1 { k * (1 + (s - 1) * 7) } else { 0 };
    // The histogram pass (K >= HIST_MIN_K): one more scan plus two sweeps of its 64 bins.
    let histogram = if k >= HIST_MIN_K as u64 { slice + 2 * 64 } else { 0 };
    slice * (1 + k.div_ceil(8)) + k + merge + histogram
}

/// The fewest source slices per query that keep [`knn_loop_bound`] under budget.
pub fn knn_splits(ns: u32, k: u32) -> Result<u32> {
    let mut s = 1;
    while s * k <= SHARED_ENTRIES && s <= 64 {
        if knn_loop_bound(ns, k, s) < LOOP_BUDGET {
            return Ok(s);
        }
        s *= 2;
    }
    Err(Error::invalid(format!("knn: {ns} sources with K = {k} exceed the kernel's loop budget")))
}

/// K within 1..=ns and the kernels' maximum, and the query count within 32 bits.
fn check_k(s: KnnShape) -> Result<()> {
    if s.k == 0 || s.k > s.ns {
        return Err(Error::invalid(format!("knn: K = {} needs at least K source points, got {}", s.k, s.ns)));
    }
    if s.k > KNN_MAX_K {
        return Err(Error::invalid(format!("knn: K = {} is above the kernel's maximum of {KNN_MAX_K}", s.k)));
    }
    let (b, nq) = (s.batch as u64, s.nq as u64);
    u32::try_from(b * nq).map_err(|_| Error::invalid(format!("knn: {b} x {nq} queries too many")))?;
    Ok(())
}

/// Sources per cloud from which the grid search is used where available:
/// below it, building the grid costs more than it saves.
pub const GRID_MIN_SOURCES: u32 = 512;

/// Whether [`knn`] runs the grid search for `s` on `gpu`.
fn grid_search(gpu: &Gpu, s: KnnShape) -> bool {
    s.ns >= GRID_MIN_SOURCES && super::knn_grid::available(gpu) && super::knn_grid::fits(gpu, s)
}

/// The `k` nearest of `source [b][ns][3]` for each of `query [b][nq][3]`, into
/// `idx [b][nq][k]` (u32, local to the cloud) and `dist2 [b][nq][k]`: the
/// launches, in order.
pub fn knn(gpu: &Gpu, s: KnnShape, query: &Buffer, source: &Buffer, idx: &Buffer, dist2: &Buffer) -> Result<Vec<Step>> {
    if grid_search(gpu, s) {
        check_k(s)?;
        return super::knn_grid::knn_grid(gpu, s, query, source, idx, dist2);
    }
    // The scan checks K itself.
    knn_scan(gpu, s, query, source, idx, dist2).map(|step| vec![step])
}

/// The brute-force launch of [`knn`] (every query scans every source), whatever the device.
pub fn knn_scan(gpu: &Gpu, s: KnnShape, query: &Buffer, source: &Buffer, idx: &Buffer, dist2: &Buffer) -> Result<Step> {
    check_k(s)?;
    let (b, nq, ns, k) = (s.batch as u64, s.nq as u64, s.ns as u64, s.k as u64);
    let splits = knn_splits(s.ns, s.k)?;
    // Queries per workgroup: as many as the partial lists fit, at most 64 and 256 invocations.
    let fit = (SHARED_ENTRIES / (splits * s.k)).min(64).min(256 / splits).max(1);
    let per_group = 1u32 << fit.ilog2();
    // The subgroup tail needs whole subgroups per slice: Q a multiple of 8.
    let entry = if gpu.subgroup_size == Some(SUBGROUP_LANES) && per_group.is_multiple_of(SUBGROUP_LANES) {
        &SUBGROUP_ENTRY
    } else {
        &ENTRY
    };
    Launch::new(gpu, entry, "knn")
        .bind(query, b * nq * 3)
        .bind(source, b * ns * 3)
        .bind(idx, b * nq * k)
        .bind(dist2, b * nq * k)
        .constant("K", s.k as f64)
        .constant("S", splits as f64)
        .constant("Q", per_group as f64)
        .params(&Params { batch: s.batch, nq: s.nq, ns: s.ns, slice: s.ns.div_ceil(splits) })
        .workgroups([s.nq.div_ceil(per_group), s.batch, 1])
}

/// CPU reference.
pub fn knn_cpu(query: &[f32], source: &[f32], batch: usize, nq: usize, ns: usize, k: usize) -> Result<(Vec<u32>, Vec<f32>)> {
    if k == 0 || k > ns {
        return Err(Error::invalid(format!("knn: K = {k} needs at least K source points, got {ns}")));
    }
    let mut idx = Vec::with_capacity(batch * nq * k);
    let mut d2 = Vec::with_capacity(batch * nq * k);
    for b in 0..batch {
        let src = &source[b * ns * 3..(b + 1) * ns * 3];
        for q in 0..nq {
            let qp = &query[(b * nq + q) * 3..(b * nq + q) * 3 + 3];
            let mut all: Vec<(f32, u32)> = (0..ns).map(|j| (super::dist2(qp, &src[j * 3..j * 3 + 3]), j as u32)).collect();
            all.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            for &(d, j) in &all[..k] {
                idx.push(j);
                d2.push(d);
            }
        }
    }
    Ok((idx, d2))
}

/// Graph op: `idx` (u32) and `dist2 [batch][nq][k]` of `query [batch][nq][3]` among `source [batch][ns][3]`.
#[derive(Clone, Debug)]
pub struct Knn {
    /// `[batch][nq][3]` query points.
    pub query: TensorId,
    /// `[batch][ns][3]` source points.
    pub source: TensorId,
    /// `[batch][nq][k]` u32 source indices, nearest first.
    pub idx: TensorId,
    /// `[batch][nq][k]` their squared distances.
    pub dist2: TensorId,
    /// Clouds.
    pub batch: usize,
    /// Queries per cloud.
    pub nq: usize,
    /// Sources per cloud.
    pub ns: usize,
    /// Neighbours per query.
    pub k: usize,
}

impl Knn {
    fn shape(&self) -> Result<KnnShape> {
        Ok(KnnShape {
            batch: to_u32("knn", "batch", self.batch)?,
            nq: to_u32("knn", "nq", self.nq)?,
            ns: to_u32("knn", "ns", self.ns)?,
            k: to_u32("knn", "k", self.k)?,
        })
    }
}

impl Op for Knn {
    fn name(&self) -> &'static str {
        "knn"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.query, self.batch * self.nq * 3), (self.source, self.batch * self.ns * 3)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        let n = self.batch * self.nq * self.k;
        vec![(self.idx, n), (self.dist2, n)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let (i, d) = knn_cpu(v.get(self.query).f32(), v.get(self.source).f32(), self.batch, self.nq, self.ns, self.k)?;
        Ok(vec![(self.idx, Value::U32(i)), (self.dist2, Value::F32(d))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let shape = self.shape()?;
        let steps = knn(gpu, shape, b.get(self.query), b.get(self.source), b.get(self.idx), b.get(self.dist2))?;
        Ok(steps.into_iter().map(Action::Kernel).collect())
    }
    fn reserve_scratch(&self, gpu: &Gpu) -> Result<()> {
        let s = self.shape()?;
        if grid_search(gpu, s) {
            super::knn_grid::scratch(gpu, s)?;
        }
        Ok(())
    }
}
