//! Size-keyed buffer pool: a planned graph acquires its intermediate slots
//! by exact (256-byte rounded) size and releases them when it is dropped, so
//! the next graph on the same device reuses them; a run itself allocates
//! nothing. `stats().allocations` lets tests check both.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// What a [`BufferPool`] has allocated so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Buffers ever created by the pool.
    pub allocations: u64,
    /// Bytes of all buffers the pool created (live or free).
    pub bytes: u64,
}

/// Cheap to clone: clones share one pool.
#[derive(Clone)]
pub struct BufferPool {
    device: wgpu::Device,
    free: Arc<Mutex<HashMap<u64, Vec<wgpu::Buffer>>>>,
    stats: Arc<Mutex<PoolStats>>,
}

impl BufferPool {
    pub(crate) fn new(device: wgpu::Device) -> Self {
        Self { device, free: Arc::default(), stats: Arc::default() }
    }

    fn bucket(bytes: u64) -> u64 {
        bytes.max(4).next_multiple_of(256)
    }

    /// A storage buffer of at least `bytes` bytes; contents are unspecified.
    pub fn acquire(&self, bytes: u64) -> wgpu::Buffer {
        let size = Self::bucket(bytes);
        if let Some(b) = self.free.lock().unwrap().get_mut(&size).and_then(|v| v.pop()) {
            return b;
        }
        let mut s = self.stats.lock().unwrap();
        s.allocations += 1;
        s.bytes += size;
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pool"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Give a buffer back for reuse.
    pub fn release(&self, buffer: wgpu::Buffer) {
        self.free.lock().unwrap().entry(buffer.size()).or_default().push(buffer);
    }

    /// Allocation counters, shared by all clones.
    pub fn stats(&self) -> PoolStats {
        *self.stats.lock().unwrap()
    }
}
