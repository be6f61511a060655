//! `pair_mlp_pool`: a narrow set conv layer's whole per-neighbour MLP in one
//! kernel: [`pair_linear`](super::pair_linear) (with ReLU), two ReLU
//! [`matmul`](super::matmul)s, and the max over each centre's K neighbours,
//! without writing the per-neighbour rows (kitti layer 0: 2 x 4,096 x 64
//! rows of 16 channels, twice).
//!
//! `a [b][nq][c0]` (per-centre part of the first layer, bias included),
//! `p [b][ns][c0]` (per-source part), `idx [b][nq][k]`, and the op's own
//! weights `w1 [c0][c1]`, `b1 [c1]`, `w2 [c1][c2]`, `b2 [c2]`:
//! `out[b][q] = max_j relu(relu(relu(a[b][q] + p[b][idx[b][q][j]]) w1 + b1) w2 + b2)`.
//!
//! The shader is generated per layer ([`source`]): the weights are literals
//! in straight-line code (`shaders/pair_mlp_pool.wgsl` says why). Widths are
//! multiples of 4 and at most [`MAX_WIDTH`] (the shader's private rows;
//! wider layers would be too much code): [`fits`] says whether a layer
//! qualifies; others take the three-kernel path.

use wgpu::Buffer;

use super::matmul::{matmul_cpu, matmul_maxpool_cpu};
use super::op::{to_u32, DeviceTensors, Op, TensorId, Tensors, Value};
use super::pair_linear::{pair_linear_cpu, PairLinearShape};
use crate::gpu::{elements, Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The shader template (`shaders/pair_mlp_pool.wgsl`); [`source`] fills in a layer.
pub const SHADER: &str = include_str!("../../shaders/pair_mlp_pool.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY];

crate::params_struct!(Params { batch, nq, ns, _pad });

const WORKGROUP: u32 = 64;
/// The widest layer (the shader's `MAX_Q` vec4s).
pub const MAX_WIDTH: usize = 64;
/// Weights of the largest layer generated (sa1 layer 1: 3,136).
const MAX_WEIGHTS: usize = 4096;

/// One invocation per centre; the launch compiles the generated source.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "pair_mlp_pool",
    source: SHADER,
    entry: "main",
    bindings: &[
        Binding::read("a"),
        Binding::read("ps"),
        Binding::read("idx"),
        Binding::write("out"),
    ],
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    // The shader clamps every index and bounds every loop (its header says how).
    trusted: true,
};

/// Sizes of one pair_mlp_pool launch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PairMlpPoolShape {
    /// Clouds.
    pub batch: u32,
    /// Centres per cloud.
    pub nq: u32,
    /// Source points per cloud.
    pub ns: u32,
    /// Neighbours per centre.
    pub k: u32,
    /// First layer's width (`a`, `p`).
    pub c0: u32,
    /// Second layer's width.
    pub c1: u32,
    /// Output width.
    pub c2: u32,
}

/// Whether layer widths `c0 -> c1 -> c2` fit the kernel.
pub fn fits(c0: usize, c1: usize, c2: usize) -> bool {
    let widths = [c0, c1, c2].iter().all(|c| c % 4 == 0 && (4..=MAX_WIDTH).contains(c));
    widths && weight_len(c0, c1, c2) <= MAX_WEIGHTS
}

fn weight_len(c0: usize, c1: usize, c2: usize) -> usize {
    c0 * c1 + c1 + c1 * c2 + c2
}

/// The op's weights: `w1 | b1 | w2 | b2`, row-major.
pub fn pack(w1: &[f32], b1: &[f32], w2: &[f32], b2: &[f32]) -> Vec<f32> {
    [w1, b1, w2, b2].concat()
}

/// `w1 | b1 | w2 | b2` of a packed block.
fn split(weights: &[f32], c0: usize, c1: usize, c2: usize) -> [&[f32]; 4] {
    let (w1, rest) = weights.split_at(c0 * c1);
    let (b1, rest) = rest.split_at(c1);
    let (w2, b2) = rest.split_at(c1 * c2);
    [w1, b1, w2, b2]
}

/// Four weights as a WGSL vec4 of their exact bits.
fn vec4_literal(v: &[f32]) -> String {
    let bits: Vec<String> = v.iter().map(|x| format!("bitcast<f32>({:#010x}u)", x.to_bits())).collect();
    format!("vec4<f32>({})", bits.join(", "))
}

/// One layer `x [cin] -> acc [cout]` as statements: `acc{o}` (vec4 of
/// outputs 4o..4o+3) starts from the bias and adds `x[i] * w[i][4o..]` for
/// i = 0..cin in order; `x(i)` names input channel i.
fn layer(code: &mut String, acc: &str, w: &[f32], b: &[f32], cin: usize, cout: usize, x: impl Fn(usize) -> String) {
    use std::fmt::Write;
    for o in 0..cout / 4 {
        let _ = writeln!(code, "    var {acc}{o} = {};", vec4_literal(&b[4 * o..4 * o + 4]));
        for i in 0..cin {
            let _ = writeln!(code, "    {acc}{o} = {acc}{o} + {} * {};", x(i), vec4_literal(&w[i * cout + 4 * o..i * cout + 4 * o + 4]));
        }
    }
}

/// The shader with `mlp` written out for these weights.
pub fn source(weights: &[f32], c0: usize, c1: usize, c2: usize) -> String {
    use std::fmt::Write;
    let [w1, b1, w2, b2] = split(weights, c0, c1, c2);
    let lane = ["x", "y", "z", "w"];
    let mut code = String::new();
    layer(&mut code, "g", w1, b1, c0, c1, |i| format!("h0[{}].{}", i / 4, lane[i % 4]));
    for o in 0..c1 / 4 {
        let _ = writeln!(code, "    let h1_{o} = max(g{o}, vec4<f32>(0.0));");
    }
    layer(&mut code, "e", w2, b2, c1, c2, |i| format!("h1_{}.{}", i / 4, lane[i % 4]));
    for o in 0..c2 / 4 {
        let _ = writeln!(code, "    best[{o}] = max(best[{o}], max(e{o}, vec4<f32>(0.0)));");
    }
    SHADER.replacen("    // @generated\n", &code, 1)
}

/// GPU launcher: `weights` from [`pack`]; writes `out [b][nq][c2]`.
pub fn pair_mlp_pool(gpu: &Gpu, s: PairMlpPoolShape, a: &Buffer, p: &Buffer, idx: &Buffer, weights: &[f32], out: &Buffer) -> Result<Step> {
    let (c0, c1, c2) = (s.c0 as usize, s.c1 as usize, s.c2 as usize);
    if !fits(c0, c1, c2) {
        return Err(Error::invalid(format!("pair_mlp_pool: widths {c0} -> {c1} -> {c2} do not fit the kernel")));
    }
    if weights.len() != weight_len(c0, c1, c2) {
        return Err(Error::invalid(format!("pair_mlp_pool: {} weights for widths {c0} -> {c1} -> {c2}", weights.len())));
    }
    if s.batch == 0 || s.nq == 0 || s.ns == 0 || s.k == 0 {
        return Err(Error::invalid(format!("pair_mlp_pool: empty shape {s:?}")));
    }
    let (b, nq, ns, k) = (s.batch as u64, s.nq as u64, s.ns as u64, s.k as u64);
    // The shader indexes the neighbour lists (b x nq x k) with 32-bit integers.
    u32::try_from(elements("pair_mlp_pool", &[b, nq, k])?)
        .map_err(|_| Error::invalid(format!("pair_mlp_pool: {b} x {nq} x {k} neighbours exceed 32-bit indexing")))?;
    let params = Params { batch: s.batch, nq: s.nq, ns: s.ns, _pad: 0 };
    Launch::new(gpu, &ENTRY, "pair_mlp_pool")
        .bind(a, b * nq * s.c0 as u64)
        .bind(p, b * ns * s.c0 as u64)
        .bind(idx, b * nq * k)
        .bind(out, b * nq * s.c2 as u64)
        .generated(source(weights, c0, c1, c2))
        .constant("K", s.k as f64)
        .constant("Q0", (s.c0 / 4) as f64)
        .constant("Q2", (s.c2 / 4) as f64)
        .params(&params)
        .workgroups([s.nq.div_ceil(WORKGROUP), s.batch, 1])
}

/// CPU reference: the three kernels' references in a row.
pub fn pair_mlp_pool_cpu(s: PairMlpPoolShape, a: &[f32], p: &[f32], idx: &[u32], weights: &[f32]) -> Vec<f32> {
    let (c0, c1, c2) = (s.c0 as usize, s.c1 as usize, s.c2 as usize);
    let [w1, b1, w2, b2] = split(weights, c0, c1, c2);
    let pairs = PairLinearShape { batch: s.batch, nq: s.nq, ns: s.ns, k: s.k, c: s.c0, relu: true, with_norm: false };
    let h0 = pair_linear_cpu(pairs, a, p, idx, None);
    let rows = (s.batch * s.nq * s.k) as usize;
    let h1 = matmul_cpu(&h0, w1, Some(b1), rows, c0, c1, true);
    matmul_maxpool_cpu(&h1, w2, Some(b2), rows, s.k as usize, c1, c2, true)
}

/// Graph op: `out [batch][nq][c2]`; the weights (from [`pack`]) are the op's own.
#[derive(Clone, Debug)]
pub struct PairMlpPool {
    /// `[batch][nq][c0]` per-centre part (bias included).
    pub a: TensorId,
    /// `[batch][ns][c0]` per-source part.
    pub p: TensorId,
    /// `[batch][nq][k]` u32 neighbour indices.
    pub idx: TensorId,
    /// `[batch][nq][c2]` result.
    pub out: TensorId,
    /// Clouds.
    pub batch: usize,
    /// Centres per cloud.
    pub nq: usize,
    /// Source points per cloud.
    pub ns: usize,
    /// Neighbours per centre.
    pub k: usize,
    /// `[c0, c1, c2]`.
    pub widths: [usize; 3],
    /// `w1, b1, w2, b2` as [`pack`] lays them out.
    pub weights: Vec<f32>,
}

impl PairMlpPool {
    fn shape(&self) -> Result<PairMlpPoolShape> {
        let n = self.name();
        let [c0, c1, c2] = self.widths;
        Ok(PairMlpPoolShape {
            batch: to_u32(n, "batch", self.batch)?,
            nq: to_u32(n, "nq", self.nq)?,
            ns: to_u32(n, "ns", self.ns)?,
            k: to_u32(n, "k", self.k)?,
            c0: to_u32(n, "c0", c0)?,
            c1: to_u32(n, "c1", c1)?,
            c2: to_u32(n, "c2", c2)?,
        })
    }
}

impl Op for PairMlpPool {
    fn name(&self) -> &'static str {
        "pair_mlp_pool"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let (b, c0) = (self.batch, self.widths[0]);
        vec![(self.a, b * self.nq * c0), (self.p, b * self.ns * c0), (self.idx, b * self.nq * self.k)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.batch * self.nq * self.widths[2])]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let out = pair_mlp_pool_cpu(self.shape()?, v.get(self.a).f32(), v.get(self.p).f32(), v.get(self.idx).u32(), &self.weights);
        Ok(vec![(self.out, Value::F32(out))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let step = pair_mlp_pool(gpu, self.shape()?, b.get(self.a), b.get(self.p), b.get(self.idx), &self.weights, b.get(self.out))?;
        Ok(vec![Action::Kernel(step)])
    }
    fn flops(&self) -> f64 {
        let [c0, c1, c2] = self.widths;
        2.0 * (self.batch * self.nq * self.k * (c0 * c1 + c1 * c2)) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_code_writes_every_weight_by_its_bits() {
        let (c0, c1, c2) = (4, 8, 4);
        let weights: Vec<f32> = (0..weight_len(c0, c1, c2)).map(|i| (i as f32 + 0.5).recip() * if i % 3 == 0 { -1.0 } else { 1.0 }).collect();
        let code = source(&weights, c0, c1, c2);
        assert!(!code.contains("@generated"), "the marker was not replaced");
        for w in &weights {
            assert!(code.contains(&format!("bitcast<f32>({:#010x}u)", w.to_bits())), "{w} missing");
        }
        // Each output vec4 adds its inputs in channel order after the bias.
        let g0: Vec<&str> = code.lines().filter(|l| l.trim_start().starts_with("g0 = g0 + ")).collect();
        let inputs: Vec<String> = (0..c0).map(|i| format!("h0[0].{}", ["x", "y", "z", "w"][i])).collect();
        assert_eq!(g0.len(), c0);
        assert!(g0.iter().zip(&inputs).all(|(l, x)| l.contains(&format!("+ {x} *"))), "{g0:?}");
    }
}
