//! Tensors (row-major arrays with a `[batch, rows, channels]` shape and a
//! dtype) and ops over them. Each op also carries the sizes its kernel needs
//! (see [`Op`]); `Graph::check` validates once at build time that every
//! tensor's shape is its length and that ops read and write whole,
//! defined tensors.

use std::sync::Arc;

pub use crate::kernels::op::{Op, TensorId};

/// `[batch, rows, channels]`.
pub type Shape = [usize; 3];
use crate::{Error, Result};

/// Element type of a tensor (both 4 bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    /// `f32`: coordinates, features, weights.
    F32,
    /// `u32`: indices (kNN, sampling).
    U32,
}

/// Where a tensor's data comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum TensorKind {
    /// Set by the caller before every run.
    Input,
    /// Fixed data (weights, constant index lists), uploaded once.
    Const(ConstData),
    /// Produced by one op.
    Temp,
}

/// A constant's data.
#[derive(Clone, Debug, PartialEq)]
pub enum ConstData {
    /// `f32` values.
    F32(Vec<f32>),
    /// `u32` values.
    U32(Vec<u32>),
}

/// One tensor of a [`Graph`].
#[derive(Clone, Debug)]
pub struct TensorInfo {
    /// Unique name (weights: the checkpoint's; outputs and intermediates: `model::names`).
    pub name: String,
    /// `[batch, rows, channels]` (per-neighbour tensors fold K into rows;
    /// weights are `[1, cin, cout]`, vectors `[1, 1, n]`).
    pub shape: Shape,
    /// Elements: the product of `shape`.
    pub len: usize,
    /// Element type.
    pub dtype: DType,
    /// Input, constant or temp.
    pub kind: TensorKind,
}

/// Tensors, ops in execution order (each with the stage label the model
/// gave it, for profiles), and the named outputs to read back.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    /// Every tensor; a [`TensorId`] indexes this.
    pub tensors: Vec<TensorInfo>,
    /// Ops in execution order.
    pub ops: Vec<Arc<dyn Op>>,
    /// Stage label of each op (same length as `ops`).
    pub stages: Vec<String>,
    /// Named outputs a run can read back.
    pub outputs: Vec<(String, TensorId)>,
}

impl Graph {
    fn add(&mut self, name: impl Into<String>, shape: Shape, dtype: DType, kind: TensorKind) -> TensorId {
        let len = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).unwrap_or(usize::MAX);
        self.tensors.push(TensorInfo { name: name.into(), shape, len, dtype, kind });
        self.tensors.len() - 1
    }
    /// An f32 input, set by the caller before every run.
    pub fn input(&mut self, name: impl Into<String>, shape: Shape) -> TensorId {
        self.add(name, shape, DType::F32, TensorKind::Input)
    }
    /// A constant vector, shape `[1, 1, len]`.
    pub fn const_f32(&mut self, name: impl Into<String>, data: Vec<f32>) -> TensorId {
        self.const_shaped(name, [1, 1, data.len()], data)
    }
    /// A constant of the given shape (weights: `[1, cin, cout]`); `data` must fill it.
    pub fn const_shaped(&mut self, name: impl Into<String>, shape: Shape, data: Vec<f32>) -> TensorId {
        let t = self.add(name, shape, DType::F32, TensorKind::Const(ConstData::F32(data)));
        self.fix_const_len(t)
    }
    /// A u32 constant of the given shape (index lists); `data` must fill it.
    pub fn const_u32(&mut self, name: impl Into<String>, shape: Shape, data: Vec<u32>) -> TensorId {
        let t = self.add(name, shape, DType::U32, TensorKind::Const(ConstData::U32(data)));
        self.fix_const_len(t)
    }
    /// A constant's `len` is what its data holds, so that `check` can name a shape it does not fill.
    fn fix_const_len(&mut self, t: TensorId) -> TensorId {
        let info = &mut self.tensors[t];
        if let TensorKind::Const(data) = &info.kind {
            info.len = match data {
                ConstData::F32(v) => v.len(),
                ConstData::U32(v) => v.len(),
            };
        }
        t
    }
    /// An intermediate, written by one op.
    pub fn temp(&mut self, name: impl Into<String>, shape: Shape, dtype: DType) -> TensorId {
        self.add(name, shape, dtype, TensorKind::Temp)
    }
    /// `[batch, rows, channels]` of a tensor.
    pub fn shape(&self, t: TensorId) -> Shape {
        self.tensors[t].shape
    }
    /// Appends `op`, labelled `stage` in profiles.
    pub fn push(&mut self, stage: impl Into<String>, op: impl Op) {
        self.ops.push(Arc::new(op));
        self.stages.push(stage.into());
    }
    /// Names `t` as an output readable after a run.
    pub fn output(&mut self, name: impl Into<String>, t: TensorId) {
        self.outputs.push((name.into(), t));
    }

    /// Every tensor's shape is its length; every op reads defined tensors of
    /// sufficient size and writes each temp once, whole.
    pub fn check(&self) -> Result<()> {
        for t in &self.tensors {
            let elems = t.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
            if elems != Some(t.len) {
                return Err(Error::invalid(format!("graph: tensor {} has shape {:?} but {} elements", t.name, t.shape, t.len)));
            }
        }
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
