//! Tensors (flat arrays with an element count and dtype) and ops over them.
//! Shapes live in the ops (each op carries the sizes its kernel needs), so a
//! tensor is just storage; `Graph::check` validates sizes once at build time.

use crate::kernels::{gather::GatherShape, pair_linear::PairLinearShape};
use crate::{Error, Result};

pub type TensorId = usize;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    F32,
    U32,
}

#[derive(Clone, Debug, PartialEq)]
pub enum TensorKind {
    /// Set by the caller before every run.
    Input,
    /// Fixed data (weights, constant index lists), uploaded once.
    Const(ConstData),
    /// Produced by one op.
    Temp,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ConstData {
    F32(Vec<f32>),
    U32(Vec<u32>),
}

#[derive(Clone, Debug)]
pub struct TensorInfo {
    pub name: String,
    pub len: usize,
    pub dtype: DType,
    pub kind: TensorKind,
}

/// One operation; field names follow the kernels' docs in `src/kernels/`.
#[derive(Clone, Debug)]
pub enum Op {
    Fps {
        xyz: TensorId,
        out: TensorId,
        batch: usize,
        n: usize,
        m: usize,
    },
    Knn {
        query: TensorId,
        source: TensorId,
        idx: TensorId,
        dist2: TensorId,
        batch: usize,
        nq: usize,
        ns: usize,
        k: usize,
    },
    Gather {
        src: TensorId,
        idx: TensorId,
        out: TensorId,
        shape: GatherShape,
    },
    Matmul {
        x: TensorId,
        w: TensorId,
        bias: Option<TensorId>,
        out: TensorId,
        rows: usize,
        cin: usize,
        cout: usize,
        relu: bool,
    },
    /// `matmul` then max over each group of `k` consecutive rows: `out [rows / k][cout]`.
    MatmulMaxPool {
        x: TensorId,
        w: TensorId,
        bias: Option<TensorId>,
        out: TensorId,
        rows: usize,
        k: usize,
        cin: usize,
        cout: usize,
        relu: bool,
    },
    PairLinear {
        a: TensorId,
        p: TensorId,
        idx: TensorId,
        norm: Option<(TensorId, TensorId, TensorId)>,
        out: TensorId,
        shape: PairLinearShape,
    },
    MaxPool {
        x: TensorId,
        out: TensorId,
        g: usize,
        k: usize,
        c: usize,
    },
    Attention {
        logits: TensorId,
        values: TensorId,
        out: TensorId,
        g: usize,
        k: usize,
        c: usize,
    },
    Interp3 {
        idx: TensorId,
        dist2: TensorId,
        feats: TensorId,
        out: TensorId,
        batch: usize,
        nq: usize,
        ns: usize,
        c: usize,
    },
    Add {
        a: TensorId,
        b: TensorId,
        out: TensorId,
        n: usize,
    },
    /// Channel concatenation: `parts` are `(tensor, channels)`, each `[rows][channels]`.
    Concat {
        parts: Vec<(TensorId, usize)>,
        out: TensorId,
        rows: usize,
    },
    /// `out = src[start .. start + len]` (elements).
    Slice {
        src: TensorId,
        out: TensorId,
        start: usize,
        len: usize,
    },
}

impl Op {
    pub fn name(&self) -> &'static str {
        match self {
            Op::Fps { .. } => "fps",
            Op::Knn { .. } => "knn",
            Op::Gather { .. } => "gather",
            Op::Matmul { .. } => "matmul",
            Op::MatmulMaxPool { .. } => "matmul_maxpool",
            Op::PairLinear { .. } => "pair_linear",
            Op::MaxPool { .. } => "maxpool",
            Op::Attention { .. } => "attention",
            Op::Interp3 { .. } => "interp3",
            Op::Add { .. } => "add",
            Op::Concat { .. } => "concat",
            Op::Slice { .. } => "slice",
        }
    }

    /// Tensors read, with the element count each read needs.
    pub fn inputs(&self) -> Vec<(TensorId, usize)> {
        match self {
            Op::Fps { xyz, batch, n, .. } => vec![(*xyz, batch * n * 3)],
            Op::Knn { query, source, batch, nq, ns, .. } => vec![(*query, batch * nq * 3), (*source, batch * ns * 3)],
            Op::Gather { src, idx, shape: s, .. } => {
                let (b, ns, nq, k, c) = (s.batch as usize, s.ns as usize, s.nq as usize, s.k as usize, s.c as usize);
                vec![(*src, b * ns * c), (*idx, b * nq * k)]
            }
            Op::Matmul { x, w, bias, rows, cin, cout, .. } | Op::MatmulMaxPool { x, w, bias, rows, cin, cout, .. } => {
                let mut v = vec![(*x, rows * cin), (*w, cin * cout)];
                if let Some(b) = bias {
                    v.push((*b, *cout));
                }
                v
            }
            Op::PairLinear { a, p, idx, norm, shape: s, .. } => {
                let (b, nq, ns, k, c) = (s.batch as usize, s.nq as usize, s.ns as usize, s.k as usize, s.c as usize);
                let mut v = vec![(*a, b * nq * c), (*p, b * ns * c), (*idx, b * nq * k)];
                if let Some((xq, xs, wn)) = norm {
                    v.extend([(*xq, b * nq * 3), (*xs, b * ns * 3), (*wn, c)]);
                }
                v
            }
            Op::MaxPool { x, g, k, c, .. } => vec![(*x, g * k * c)],
            Op::Attention { logits, values, g, k, c, .. } => vec![(*logits, g * k * c), (*values, g * k * c)],
            Op::Interp3 { idx, dist2, feats, batch, nq, ns, c, .. } => {
                vec![(*idx, batch * nq * 3), (*dist2, batch * nq * 3), (*feats, batch * ns * c)]
            }
            Op::Add { a, b, n, .. } => vec![(*a, *n), (*b, *n)],
            Op::Concat { parts, rows, .. } => parts.iter().map(|(t, c)| (*t, rows * c)).collect(),
            Op::Slice { src, start, len, .. } => vec![(*src, start + len)],
        }
    }

    /// Tensors written, with their element counts.
    pub fn outputs(&self) -> Vec<(TensorId, usize)> {
        match self {
            Op::Fps { out, batch, m, .. } => vec![(*out, batch * m)],
            Op::Knn { idx, dist2, batch, nq, k, .. } => vec![(*idx, batch * nq * k), (*dist2, batch * nq * k)],
            Op::Gather { out, shape: s, .. } => vec![(*out, (s.batch * s.nq * s.k * s.c) as usize)],
            Op::Matmul { out, rows, cout, .. } => vec![(*out, rows * cout)],
            Op::MatmulMaxPool { out, rows, k, cout, .. } => vec![(*out, rows / k * cout)],
            Op::PairLinear { out, shape: s, .. } => vec![(*out, (s.batch * s.nq * s.k * s.c) as usize)],
            Op::MaxPool { out, g, c, .. } => vec![(*out, g * c)],
            Op::Attention { out, g, c, .. } => vec![(*out, g * c)],
            Op::Interp3 { out, batch, nq, c, .. } => vec![(*out, batch * nq * c)],
            Op::Add { out, n, .. } => vec![(*out, *n)],
            Op::Concat { parts, out, rows } => vec![(*out, rows * parts.iter().map(|p| p.1).sum::<usize>())],
            Op::Slice { out, len, .. } => vec![(*out, *len)],
        }
    }
}

/// Tensors, ops in execution order, and the named outputs to read back.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    pub tensors: Vec<TensorInfo>,
    pub ops: Vec<Op>,
    pub outputs: Vec<(String, TensorId)>,
}

impl Graph {
    fn add(&mut self, name: impl Into<String>, len: usize, dtype: DType, kind: TensorKind) -> TensorId {
        self.tensors.push(TensorInfo { name: name.into(), len, dtype, kind });
        self.tensors.len() - 1
    }
    pub fn input(&mut self, name: impl Into<String>, len: usize) -> TensorId {
        self.add(name, len, DType::F32, TensorKind::Input)
    }
    pub fn const_f32(&mut self, name: impl Into<String>, data: Vec<f32>) -> TensorId {
        let len = data.len();
        self.add(name, len, DType::F32, TensorKind::Const(ConstData::F32(data)))
    }
    pub fn const_u32(&mut self, name: impl Into<String>, data: Vec<u32>) -> TensorId {
        let len = data.len();
        self.add(name, len, DType::U32, TensorKind::Const(ConstData::U32(data)))
    }
    pub fn temp(&mut self, name: impl Into<String>, len: usize, dtype: DType) -> TensorId {
        self.add(name, len, dtype, TensorKind::Temp)
    }
    pub fn push(&mut self, op: Op) {
        self.ops.push(op);
    }
    pub fn output(&mut self, name: impl Into<String>, t: TensorId) {
        self.outputs.push((name.into(), t));
    }

    /// Every op reads defined tensors of sufficient size and writes each temp once.
    pub fn check(&self) -> Result<()> {
        let mut defined: Vec<bool> = self.tensors.iter().map(|t| !matches!(t.kind, TensorKind::Temp)).collect();
        for (i, op) in self.ops.iter().enumerate() {
            for (t, need) in op.inputs() {
                let info = &self.tensors[t];
                if !defined[t] {
                    return Err(Error::invalid(format!(
                        "graph: op {i} ({}) reads {} before it is written",
                        op.name(),
                        info.name
                    )));
                }
                if info.len < need {
                    return Err(Error::invalid(format!(
                        "graph: op {i} ({}) reads {} elements of {} which has {}",
                        op.name(),
                        need,
                        info.name,
                        info.len
                    )));
                }
            }
            for (t, len) in op.outputs() {
                let info = &self.tensors[t];
                if defined[t] || info.len != len {
                    return Err(Error::invalid(format!(
                        "graph: op {i} ({}) writes {} badly (len {} vs {})",
                        op.name(),
                        info.name,
                        info.len,
                        len
                    )));
                }
                defined[t] = true;
            }
        }
        for (name, t) in &self.outputs {
            if !defined[*t] {
                return Err(Error::invalid(format!("graph: output {name} is never written")));
            }
        }
        Ok(())
    }
}
