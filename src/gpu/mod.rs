//! GPU runtime: adapter and device selection, buffers (with a pool), a
//! pipeline cache, recorded steps, and one readback path with a timeout.
//!
//! Nothing here knows about HALFlow or about any particular kernel.

mod context;
mod pool;
mod step;

pub use context::{list_adapters, AdapterSummary, Gpu, GpuOptions, REQUIRED_STORAGE_BUFFERS};
pub use pool::{BufferPool, PoolStats};
pub use step::{groups_1d, Step};
