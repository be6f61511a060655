//! Tensors (flat arrays with an element count and dtype) and ops over them.
//! Shapes live in the ops (each op carries the sizes its kernel needs, see
//! [`Op`]), so a tensor is just storage; `Graph::check` validates sizes once
//! at build time.

use std::sync::Arc;

pub use crate::kernels::op::{Op, TensorId};
use crate::{Error, Result};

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

/// Tensors, ops in execution order (each with the stage label the model
/// gave it, for profiles), and the named outputs to read back.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    pub tensors: Vec<TensorInfo>,
    pub ops: Vec<Arc<dyn Op>>,
    pub stages: Vec<String>,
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
    /// Appends `op`, labelled `stage` in profiles.
    pub fn push(&mut self, stage: impl Into<String>, op: impl Op) {
        self.ops.push(Arc::new(op));
        self.stages.push(stage.into());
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
