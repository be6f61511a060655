//! `slice`: `out = src[start .. start + len]` (elements), and `stack`, its
//! inverse: buffer copies on the device (no shader), how a batch-2 tensor is
//! split into its clouds and put back together.

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value};
use crate::gpu::{Action, Gpu};
use crate::Result;

/// Graph op: `out = src[start .. start + len]` (elements, any dtype).
#[derive(Clone, Debug)]
pub struct Slice {
    /// The tensor sliced.
    pub src: TensorId,
    /// The `len` elements.
    pub out: TensorId,
    /// First element taken.
    pub start: usize,
    /// Elements taken.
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
    fn launch(&self, _gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        Ok(vec![Action::Copy {
            src: b.get(self.src).clone(),
            src_offset: self.start as u64 * 4,
            dst: b.get(self.out).clone(),
            dst_offset: 0,
            bytes: self.len as u64 * 4,
        }])
    }
}

/// `out = parts[0] ⊕ parts[1] ⊕ ...` (whole tensors, end to end; `lens` their element counts).
#[derive(Clone, Debug)]
pub struct Stack {
    /// The tensors, in order.
    pub parts: Vec<TensorId>,
    /// Elements of each part.
    pub lens: Vec<usize>,
    /// Their concatenation.
    pub out: TensorId,
}

impl Op for Stack {
    fn name(&self) -> &'static str {
        "stack"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        self.parts.iter().copied().zip(self.lens.iter().copied()).collect()
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.lens.iter().sum())]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let mut f = Vec::new();
        let mut u = Vec::new();
        for (&t, &len) in self.parts.iter().zip(&self.lens) {
            match v.get(t) {
                Value::F32(x) => f.extend_from_slice(&x[..len]),
                Value::U32(x) => u.extend_from_slice(&x[..len]),
            }
        }
        Ok(vec![(self.out, if u.is_empty() { Value::F32(f) } else { Value::U32(u) })])
    }
    fn launch(&self, _gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let mut at = 0u64;
        let mut copies = Vec::new();
        for (&t, &len) in self.parts.iter().zip(&self.lens) {
            let bytes = len as u64 * 4;
            copies.push(Action::Copy {
                src: b.get(t).clone(),
                src_offset: 0,
                dst: b.get(self.out).clone(),
                dst_offset: at,
                bytes,
            });
            at += bytes;
        }
        Ok(copies)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Values(Vec<Value>);
    impl Tensors<Value> for Values {
        fn get(&self, t: TensorId) -> &Value {
            &self.0[t]
        }
    }

    #[test]
    fn stack_puts_the_parts_end_to_end_and_slice_takes_them_back() {
        let v = Values(vec![Value::F32(vec![1.0, 2.0, 3.0]), Value::F32(vec![4.0, 5.0, 6.0]), Value::U32(vec![7, 8])]);
        let stack = Stack { parts: vec![0, 1], lens: vec![3, 3], out: 3 };
        assert_eq!(stack.outputs(), vec![(3, 6)]);
        let out = stack.run_cpu(&v).unwrap();
        assert_eq!(out[0].1, Value::F32(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        let whole = Values(vec![out[0].1.clone()]);
        let second = Slice { src: 0, out: 1, start: 3, len: 3 }.run_cpu(&whole).unwrap();
        assert_eq!(second[0].1, Value::F32(vec![4.0, 5.0, 6.0]));
        let ints = Stack { parts: vec![2, 2], lens: vec![2, 2], out: 3 }.run_cpu(&v).unwrap();
        assert_eq!(ints[0].1, Value::U32(vec![7, 8, 7, 8]));
    }
}
