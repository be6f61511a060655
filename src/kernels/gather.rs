//! `gather`: rows of a per-point tensor picked by an index list.
//!
//! `src [b][ns][c]`, `idx [b][nq][k]` (local to batch b):
//! `out[b][q][j][:] = src[b][idx[b][q][j]][:]`.
//! With `k = 1` this is a plain row gather (sampled points, FPS results).

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value};
use crate::gpu::{elements, Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/gather.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/gather.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY];

/// Sizes of one [`gather`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GatherShape {
    /// Clouds.
    pub batch: u32,
    /// Source rows per cloud.
    pub ns: u32,
    /// Query points per cloud.
    pub nq: u32,
    /// Indices per query point.
    pub k: u32,
    /// Channels per row.
    pub c: u32,
}

crate::params_struct!(Params { batch, ns, nq, k, c, _pad0, _pad1, _pad2 });

const WORKGROUP: u32 = 256;

/// One invocation per (query, neighbour) pair.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "gather",
    source: SHADER,
    entry: "main",
    bindings: &[Binding::read("src"), Binding::read("idx"), Binding::write("out")],
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: false,
};

/// GPU `out[b][q][j][:] = src[b][idx[b][q][j]][:]`; indices must be below `ns`.
pub fn gather(gpu: &Gpu, s: GatherShape, src: &Buffer, idx: &Buffer, out: &Buffer) -> Result<Step> {
    let (b, ns, nq, k, c) = (s.batch as u64, s.ns as u64, s.nq as u64, s.k as u64, s.c as u64);
    let total = elements("gather", &[b, nq, k, c])?;
    if u32::try_from(total).is_err() {
        return Err(Error::invalid(format!("gather: {total} outputs exceed the kernel's 32-bit indexing")));
    }
    // One invocation per pair: the pairs of a cloud along x, the clouds along y.
    let pairs = (nq * k) as u32;
    Launch::new(gpu, &ENTRY, "gather")
        .bind(src, b * ns * c)
        .bind(idx, b * nq * k)
        .bind(out, total)
        .params(&Params { batch: s.batch, ns: s.ns, nq: s.nq, k: s.k, c: s.c, ..Default::default() })
        .workgroups([pairs.div_ceil(WORKGROUP), s.batch, 1])
}

/// CPU reference.
pub fn gather_cpu(s: GatherShape, src: &[f32], idx: &[u32]) -> Vec<f32> {
    let (ns, nq, k, c) = (s.ns as usize, s.nq as usize, s.k as usize, s.c as usize);
    let mut out = Vec::with_capacity(s.batch as usize * nq * k * c);
    for b in 0..s.batch as usize {
        for q in 0..nq {
            for j in 0..k {
                let row = idx[(b * nq + q) * k + j] as usize;
                out.extend_from_slice(&src[(b * ns + row) * c..(b * ns + row + 1) * c]);
            }
        }
    }
    out
}

/// Graph op: `out [batch][nq][k][c]` = rows of `src [batch][ns][c]` picked by `idx [batch][nq][k]`.
#[derive(Clone, Debug)]
pub struct Gather {
    /// `[batch][ns][c]` rows.
    pub src: TensorId,
    /// `[batch][nq][k]` u32 row indices.
    pub idx: TensorId,
    /// `[batch][nq][k][c]` gathered rows.
    pub out: TensorId,
    /// The sizes.
    pub shape: GatherShape,
}

impl Op for Gather {
    fn name(&self) -> &'static str {
        "gather"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let s = self.shape;
        vec![(self.src, (s.batch * s.ns * s.c) as usize), (self.idx, (s.batch * s.nq * s.k) as usize)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        let s = self.shape;
        vec![(self.out, s.batch as usize * s.nq as usize * s.k as usize * s.c as usize)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        Ok(vec![(self.out, Value::F32(gather_cpu(self.shape, v.get(self.src).f32(), v.get(self.idx).u32())))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        Ok(vec![Action::Kernel(gather(gpu, self.shape, b.get(self.src), b.get(self.idx), b.get(self.out))?)])
    }
}
