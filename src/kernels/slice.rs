//! `slice`: `out = src[start .. start + len]` (elements), a buffer copy on
//! the device (no shader): how a batch-2 tensor is split into its clouds.

use super::op::{Op, TensorId, Tensors, Value};
use crate::gpu::{Action, Gpu};
use crate::Result;

#[derive(Clone, Debug)]
pub struct Slice {
    pub src: TensorId,
    pub out: TensorId,
    pub start: usize,
    pub len: usize,
}

impl Op for Slice {
    fn name(&self) -> &'static str {
        "slice"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.src, self.start + self.len)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.len)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let range = self.start..self.start + self.len;
        let out = match v.get(self.src) {
            Value::F32(v) => Value::F32(v[range].to_vec()),
            Value::U32(v) => Value::U32(v[range].to_vec()),
        };
        Ok(vec![(self.out, out)])
    }
    fn launch(&self, _gpu: &Gpu, b: &dyn Tensors<wgpu::Buffer>) -> Result<Vec<Action>> {
        Ok(vec![Action::Copy {
            src: b.get(self.src).clone(),
            src_offset: self.start as u64 * 4,
            dst: b.get(self.out).clone(),
            bytes: self.len as u64 * 4,
        }])
    }
}
