//! `pair_linear`: the first layer of a per-neighbour MLP, from per-point
//! partial products instead of a materialised concatenation.
//!
//! For an MLP whose input per (query q, neighbour j) is a concatenation of a
//! per-query part, a per-source part and the pair's distance, `W [a ⊕ s ⊕ n]
//! = W_a a + W_s s + n w_n`: the two matmuls run once per point, and this op
//! adds them up per pair (plus the distance term) and applies the activation.
//!
//! `a [b][nq][c]` (per-query part, bias included), `p [b][ns][c]` (per-source
//! part), `idx [b][nq][k]`, and when `with_norm`: `xq [b][nq][3]`,
//! `xs [b][ns][3]`, `wn [c]`:
//! `out[b][q][j][ch] = act(a[b][q][ch] + p[b][idx][ch] + |xs[b][idx] - xq[b][q]| * wn[ch])`
//! with `|d| = sqrt(dx² + dy² + dz² + 1e-20)` (the released graph's norm).

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value};
use crate::gpu::{elements, Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/pair_linear.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/pair_linear.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY, &ENTRY4];

crate::params_struct!(Params { batch, nq, ns, k, c, groups, with_norm, _pad });

const WORKGROUP: u32 = 64;

/// One channel per load and store (any `c`).
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "pair_linear",
    source: SHADER,
    entry: "main",
    bindings: &[
        Binding::read("a"),
        Binding::read("ps"),
        Binding::read("idx"),
        Binding::read("xq"),
        Binding::read("xs"),
        Binding::read("wn"),
        Binding::write("out"),
    ],
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: false,
};

/// Four channels per load and store, where `c` is a multiple of 4.
pub const ENTRY4: ShaderEntry = ShaderEntry {
    shader: "pair_linear",
    source: SHADER,
    entry: "main4",
    bindings: &[
        Binding::read("a4"),
        Binding::read("ps4"),
        Binding::read("idx"),
        Binding::read("xq"),
        Binding::read("xs"),
        Binding::read("wn4"),
        Binding::write("out4"),
    ],
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: false,
};

/// GPU launcher. `norm` is `(xq [b][nq][3], xs [b][ns][3], wn [c])` and must be
/// given exactly when `s.with_norm`. Writes `out [b][nq][k][c]`.
pub fn pair_linear(
    gpu: &Gpu,
    s: PairLinearShape,
    a: &Buffer,
    p: &Buffer,
    idx: &Buffer,
    norm: Option<(&Buffer, &Buffer, &Buffer)>,
    out: &Buffer,
) -> Result<Step> {
    if s.with_norm != norm.is_some() {
        return Err(Error::invalid(format!(
            "pair_linear: with_norm is {} but norm buffers {} given",
            s.with_norm,
            if norm.is_some() { "are" } else { "are not" }
        )));
    }
    if s.c == 0 || s.nq == 0 || s.k == 0 || s.batch == 0 {
        return Err(Error::invalid(format!("pair_linear: empty shape {s:?}")));
    }
    let (b, nq, ns, k, c) = (s.batch as u64, s.nq as u64, s.ns as u64, s.k as u64, s.c as u64);
    let groups = s.c.div_ceil(4);
    let params = Params { batch: s.batch, nq: s.nq, ns: s.ns, k: s.k, c: s.c, groups, with_norm: s.with_norm as u32, _pad: 0 };
    let entry = if s.c.is_multiple_of(4) { &ENTRY4 } else { &ENTRY };
    let launch = Launch::new(gpu, entry, "pair_linear").bind(a, b * nq * c).bind(p, b * ns * c).bind(idx, b * nq * k);
    // Without the norm term the shader never reads bindings 3..5; `a` stands in.
    let launch = match norm {
        Some((xq, xs, wn)) => launch.bind(xq, b * nq * 3).bind(xs, b * ns * 3).bind(wn, c),
        None => launch.unused(a).unused(a).unused(a),
    };
    let pairs = u32::try_from(elements("pair_linear", &[nq, k])?)
        .map_err(|_| Error::invalid(format!("pair_linear: {nq} x {k} pairs per cloud exceed 32-bit indexing")))?;
    launch
        .bind(out, elements("pair_linear", &[b, nq, k, c])?)
        .constant("RELU", s.relu as u32 as f64)
        .constant("K", s.k as f64)
        .params(&params)
        .workgroups([pairs.div_ceil(WORKGROUP), s.batch, 1])
}

/// Sizes and options of one pair_linear launch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PairLinearShape {
    /// Clouds.
    pub batch: u32,
    /// Query points per cloud.
    pub nq: u32,
    /// Source points per cloud.
    pub ns: u32,
    /// Neighbours per query.
    pub k: u32,
    /// Output channels.
    pub c: u32,
    /// ReLU (else linear).
    pub relu: bool,
    /// Add the pair-distance term `|xs - xq| * wn`.
    pub with_norm: bool,
}

/// Norm used by the cost volumes: `sqrt(|d|² + 1e-20)`.
#[inline]
pub fn pair_norm(xq: &[f32], xs: &[f32]) -> f32 {
    (super::dist2(xq, xs) + 1e-20).sqrt()
}

/// CPU reference.
pub fn pair_linear_cpu(
    s: PairLinearShape,
    a: &[f32],
    p: &[f32],
    idx: &[u32],
    norm: Option<(&[f32], &[f32], &[f32])>,
) -> Vec<f32> {
    let (nq, ns, k, c) = (s.nq as usize, s.ns as usize, s.k as usize, s.c as usize);
    let mut out = Vec::with_capacity(s.batch as usize * nq * k * c);
    for b in 0..s.batch as usize {
        for q in 0..nq {
            for j in 0..k {
                let row = idx[(b * nq + q) * k + j] as usize;
                let n = norm.map(|(xq, xs, _)| {
                    pair_norm(&xq[(b * nq + q) * 3..(b * nq + q) * 3 + 3], &xs[(b * ns + row) * 3..(b * ns + row) * 3 + 3])
                });
                for ch in 0..c {
                    let mut v = a[(b * nq + q) * c + ch] + p[(b * ns + row) * c + ch];
                    if let (Some(n), Some((_, _, wn))) = (n, norm) {
                        v += n * wn[ch];
                    }
                    out.push(if s.relu { v.max(0.0) } else { v });
                }
            }
        }
    }
    out
}

/// Graph op: `out [batch][nq][k][c]` from the per-point parts `a`, `p` and,
/// with `norm = (xq, xs, wn)`, the pair-distance term.
#[derive(Clone, Debug)]
pub struct PairLinear {
    /// `[batch][nq][c]` per-query part (bias included).
    pub a: TensorId,
    /// `[batch][ns][c]` per-source part.
    pub p: TensorId,
    /// `[batch][nq][k]` u32 neighbour indices.
    pub idx: TensorId,
    /// `(xq [batch][nq][3], xs [batch][ns][3], wn [c])` for the distance term.
    pub norm: Option<(TensorId, TensorId, TensorId)>,
    /// `[batch][nq][k][c]` result.
    pub out: TensorId,
    /// Sizes and options (`with_norm` must match `norm`).
    pub shape: PairLinearShape,
}

impl Op for PairLinear {
    fn name(&self) -> &'static str {
        "pair_linear"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let s = self.shape;
        let (b, nq, ns, k, c) = (s.batch as usize, s.nq as usize, s.ns as usize, s.k as usize, s.c as usize);
        let mut v = vec![(self.a, b * nq * c), (self.p, b * ns * c), (self.idx, b * nq * k)];
        if let Some((xq, xs, wn)) = self.norm {
            v.extend([(xq, b * nq * 3), (xs, b * ns * 3), (wn, c)]);
        }
        v
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        let s = self.shape;
        vec![(self.out, s.batch as usize * s.nq as usize * s.k as usize * s.c as usize)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let norm = self.norm.map(|(q, s, w)| (v.get(q).f32(), v.get(s).f32(), v.get(w).f32()));
        let out = pair_linear_cpu(self.shape, v.get(self.a).f32(), v.get(self.p).f32(), v.get(self.idx).u32(), norm);
        Ok(vec![(self.out, Value::F32(out))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let norm = self.norm.map(|(q, s, w)| (b.get(q), b.get(s), b.get(w)));
        let step = pair_linear(gpu, self.shape, b.get(self.a), b.get(self.p), b.get(self.idx), norm, b.get(self.out))?;
        Ok(vec![Action::Kernel(step)])
    }
}
