//! GPU runtime: adapter and device selection, buffers (with a pool), flat
//! textures (f32 arrays in rgba32float textures, for kernels that read them
//! faster than storage buffers on lavapipe), a pipeline cache, one launch
//! builder, recorded steps, and one readback path with a timeout. Device
//! faults (no adapter, validation errors, device loss, timeouts) come back as
//! [`crate::Error::Gpu`], never as panics.
//!
//! Nothing here knows about HALFlow or about any particular kernel.

mod context;
mod launch;
mod pool;
mod step;
mod texture;

pub use context::{list_adapters, AdapterSummary, Gpu, GpuOptions, WEBGPU_STORAGE_BUFFERS};
pub use launch::{elements, Access, Binding, Field, Launch, ShaderEntry};
pub use pool::{BufferPool, PoolStats};
pub use step::{encode, groups_1d, Action, Step};
pub use texture::{FlatTexture, TEXELS_PER_ROW};

/// wgpu error texts span several lines; our errors are one line each.
pub(crate) use crate::error::one_line;
