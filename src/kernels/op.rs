//! The op interface: what the graph IR, the planner and both executors need
//! of an op, implemented once per op next to its kernel. The executors
//! dispatch through it and have no per-op code.

use std::any::Any;
use std::fmt::Debug;

use crate::gpu::{Action, FlatTexture, Gpu};
use crate::{Error, Result};

/// Index of a tensor in its graph.
pub type TensorId = usize;

/// A tensor's contents on the host (the CPU executor's values).
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// An f32 tensor.
    F32(Vec<f32>),
    /// A u32 tensor (indices).
    U32(Vec<u32>),
}

impl Value {
    /// The f32 values; panics on a u32 tensor (a graph built wrong).
    pub fn f32(&self) -> &[f32] {
        match self {
            Value::F32(v) => v,
            Value::U32(_) => panic!("expected f32 tensor"),
        }
    }
    /// The u32 values; panics on an f32 tensor (a graph built wrong).
    pub fn u32(&self) -> &[u32] {
        match self {
            Value::U32(v) => v,
            Value::F32(_) => panic!("expected u32 tensor"),
        }
    }
}

/// Where an executor keeps each tensor: host values or device buffers.
pub trait Tensors<T> {
    /// Tensor `t`'s storage.
    fn get(&self, t: TensorId) -> &T;
}

/// The GPU executor's tensors: storage buffers, and the constants it
/// uploaded as flat textures instead (see [`Op::const_texture`]).
pub trait DeviceTensors: Tensors<wgpu::Buffer> {
    /// Constant `t` as a flat texture, when it was uploaded as one (then it has no buffer).
    fn texture(&self, t: TensorId) -> Option<&FlatTexture>;
}

/// One operation of a graph.
pub trait Op: Debug + Send + Sync + Any {
    /// Kernel name, for messages.
    fn name(&self) -> &'static str;
    /// Tensors read, with the element count each read needs.
    fn inputs(&self) -> Vec<(TensorId, usize)>;
    /// Tensors written, with their element counts.
    fn outputs(&self) -> Vec<(TensorId, usize)>;
    /// The CPU reference: the values of the outputs.
    fn run_cpu(&self, values: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>>;
    /// The GPU launches (recorded once, replayed every run).
    fn launch(&self, gpu: &Gpu, buffers: &dyn DeviceTensors) -> Result<Vec<Action>>;
    /// The device layout of constant input `t` when it differs from the
    /// host's (packed weights); `None` uploads it as it is.
    fn pack_const(&self, _t: TensorId, _data: &[f32]) -> Option<Vec<f32>> {
        None
    }
    /// Whether this op reads constant input `t` (in its packed layout) only
    /// from a flat texture on `gpu`: the executor then uploads it as one and
    /// keeps no buffer of it, provided every op reading `t` says so.
    fn const_texture(&self, _gpu: &Gpu, _t: TensorId) -> bool {
        false
    }
    /// Sizes the device-wide scratch this op's launch takes (see
    /// [`Gpu::scratch_texture`]): called for every op, one at a time, before
    /// the launches are recorded in parallel, so that no launch records a
    /// scratch that a later one outgrows (and keeps alive).
    fn reserve_scratch(&self, _gpu: &Gpu) -> Result<()> {
        Ok(())
    }
    /// Floating-point operations of one run (the bench's work figure).
    fn flops(&self) -> f64 {
        0.0
    }
}

/// A graph size as a kernel's 32-bit count, or an error naming the op.
pub fn to_u32(op: &str, what: &str, v: usize) -> Result<u32> {
    u32::try_from(v).map_err(|_| Error::invalid(format!("{op}: {what} = {v} exceeds the kernel's 32-bit sizes")))
}
