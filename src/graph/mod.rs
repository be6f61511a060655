//! A small graph IR for point-cloud networks, its planner and two executors:
//! [`cpu`] (the kernels' CPU references, for tests) and [`gpu`] (recorded WGSL
//! steps replayed per run). Nothing here knows about HALFlow.

pub mod cpu;
pub mod gpu;
mod ir;
mod plan;
pub mod profile;

pub use ir::{ConstData, DType, Graph, Op, Shape, TensorId, TensorInfo, TensorKind};
pub use plan::{plan, Plan};
