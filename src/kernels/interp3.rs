//! `interp3`: inverse-squared-distance interpolation from the 3 nearest source
//! points (found by `knn` with K = 3).
//!
//! `idx [b][nq][3]`, `dist2 [b][nq][3]`, `feats [b][ns][c]` → `[b][nq][c]`,
//! weights `1 / max(d², 1e-10)` normalised to sum 1.

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{elements, Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/interp3.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/interp3.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY];

/// One invocation per output element.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "interp3",
    source: SHADER,
    entry: "main",
    bindings: &[Binding::read("idx"), Binding::read("dist2"), Binding::read("feats"), Binding::write("out")],
    params: Params::LAYOUT,
    workgroup: Some(256),
    trusted: false,
};

/// Sizes of one [`interp3`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Interp3Shape {
    /// Clouds.
    pub batch: u32,
    /// Query (output) points per cloud.
    pub nq: u32,
    /// Source points per cloud (rows of `feats`).
    pub ns: u32,
    /// Channels.
    pub c: u32,
}

crate::params_struct!(Params { total, nq, ns, c });

/// Interpolates `feats [b][ns][c]` onto the queries of `idx`/`dist2 [b][nq][3]`
/// (from `knn` with K = 3) into `out [b][nq][c]`. Indices must be below `ns`.
pub fn interp3(gpu: &Gpu, s: Interp3Shape, idx: &Buffer, dist2: &Buffer, feats: &Buffer, out: &Buffer) -> Result<Step> {
    if s.ns == 0 {
        return Err(Error::invalid("interp3: no source points"));
    }
    let (b, nq, ns, c) = (s.batch as u64, s.nq as u64, s.ns as u64, s.c as u64);
    let total = elements("interp3", &[b, nq, c])?;
    Launch::new(gpu, &ENTRY, "interp3")
        .bind(idx, b * nq * 3)
        .bind(dist2, b * nq * 3)
        .bind(feats, b * ns * c)
        .bind(out, total)
        .params(&Params { total: total as u32, nq: s.nq, ns: s.ns, c: s.c })
        .invocations(total)
}

/// CPU reference.
pub fn interp3_cpu(idx: &[u32], dist2: &[f32], feats: &[f32], batch: usize, nq: usize, ns: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; batch * nq * c];
    for b in 0..batch {
        for q in 0..nq {
            let base = (b * nq + q) * 3;
            let w: Vec<f32> = (0..3).map(|j| 1.0 / dist2[base + j].max(1e-10)).collect();
            let sum: f32 = w.iter().sum();
            for j in 0..3 {
                let row = (b * ns + idx[base + j] as usize) * c;
                let wj = w[j] / sum;
                for ch in 0..c {
                    out[(b * nq + q) * c + ch] += wj * feats[row + ch];
                }
            }
        }
    }
    out
}

/// Graph op: `out [batch][nq][c]` interpolated from `feats [batch][ns][c]` by a 3-NN `idx`/`dist2`.
#[derive(Clone, Debug)]
pub struct Interp3 {
    /// `[batch][nq][3]` u32 source indices (3-NN).
    pub idx: TensorId,
    /// `[batch][nq][3]` their squared distances.
    pub dist2: TensorId,
    /// `[batch][ns][c]` source features.
    pub feats: TensorId,
    /// `[batch][nq][c]` interpolated features.
    pub out: TensorId,
    /// Clouds.
    pub batch: usize,
    /// Query points per cloud.
    pub nq: usize,
    /// Source points per cloud.
    pub ns: usize,
    /// Channels.
    pub c: usize,
}

impl Op for Interp3 {
    fn name(&self) -> &'static str {
        "interp3"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let (b, nq, ns, c) = (self.batch, self.nq, self.ns, self.c);
        vec![(self.idx, b * nq * 3), (self.dist2, b * nq * 3), (self.feats, b * ns * c)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.batch * self.nq * self.c)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let (i, d, f) = (v.get(self.idx).u32(), v.get(self.dist2).f32(), v.get(self.feats).f32());
        Ok(vec![(self.out, Value::F32(interp3_cpu(i, d, f, self.batch, self.nq, self.ns, self.c)))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let shape = Interp3Shape {
            batch: to_u32("interp3", "batch", self.batch)?,
            nq: to_u32("interp3", "nq", self.nq)?,
            ns: to_u32("interp3", "ns", self.ns)?,
            c: to_u32("interp3", "c", self.c)?,
        };
        let step = interp3(gpu, shape, b.get(self.idx), b.get(self.dist2), b.get(self.feats), b.get(self.out))?;
        Ok(vec![Action::Kernel(step)])
    }
}
