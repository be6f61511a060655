//! `attention`: per-channel softmax over a neighbour axis and the weighted sum.
//!
//! `logits [g][k][c]`, `values [g][k][c]` → `out[g][ch] = Σ_j softmax_j(logits[g][·][ch]) * values[g][j][ch]`
//! (softmax with the maximum subtracted first, as every stable softmax does).

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{elements, Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/attention.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/attention.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY];

crate::params_struct!(Params { g, k, c, _pad });

/// The softmax-weighted sum, one invocation per `[g][c]` output.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "attention",
    source: SHADER,
    entry: "main",
    bindings: &[Binding::read("logits"), Binding::read("values"), Binding::write("out")],
    params: Params::LAYOUT,
    workgroup: Some(64),
    trusted: false,
};

/// GPU launcher: `logits [g][k][c]`, `values [g][k][c]` → `out [g][c]`.
pub fn attention(gpu: &Gpu, g: u32, k: u32, c: u32, logits: &Buffer, values: &Buffer, out: &Buffer) -> Result<Step> {
    if g == 0 || k == 0 || c == 0 {
        return Err(Error::invalid(format!("attention: empty shape g={g} k={k} c={c}")));
    }
    let n = elements("attention", &[g as u64, k as u64, c as u64])?;
    Launch::new(gpu, &ENTRY, "attention")
        .bind(logits, n)
        .bind(values, n)
        .bind(out, g as u64 * c as u64)
        .params(&Params { g, k, c, _pad: 0 })
        .invocations(g as u64 * c as u64)
}

/// CPU reference.
pub fn attention_cpu(logits: &[f32], values: &[f32], g: usize, k: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; g * c];
    for gi in 0..g {
        for ch in 0..c {
            let at = |j: usize| (gi * k + j) * c + ch;
            let m = (0..k).map(|j| logits[at(j)]).fold(f32::NEG_INFINITY, f32::max);
            let mut den = 0f32;
            let mut num = 0f32;
            for j in 0..k {
                let e = (logits[at(j)] - m).exp();
                den += e;
                num += e * values[at(j)];
            }
            out[gi * c + ch] = num / den;
        }
    }
    out
}

/// Graph op: `out [g][c]` = softmax over `k` of `logits [g][k][c]` weighting `values [g][k][c]`.
#[derive(Clone, Debug)]
pub struct Attention {
    /// `[g][k][c]` scores.
    pub logits: TensorId,
    /// `[g][k][c]` values weighted.
    pub values: TensorId,
    /// `[g][c]` result.
    pub out: TensorId,
    /// Groups (query points).
    pub g: usize,
    /// Neighbours per group (the softmax axis).
    pub k: usize,
    /// Channels.
    pub c: usize,
}

impl Op for Attention {
    fn name(&self) -> &'static str {
        "attention"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let n = self.g * self.k * self.c;
        vec![(self.logits, n), (self.values, n)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.g * self.c)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let out = attention_cpu(v.get(self.logits).f32(), v.get(self.values).f32(), self.g, self.k, self.c);
        Ok(vec![(self.out, Value::F32(out))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let (g, k, c) = (to_u32("attention", "g", self.g)?, to_u32("attention", "k", self.k)?, to_u32("attention", "c", self.c)?);
        Ok(vec![Action::Kernel(attention(gpu, g, k, c, b.get(self.logits), b.get(self.values), b.get(self.out))?)])
    }
}
