//! Compute kernels. One op = three places with the same name:
//! `shaders/<op>.wgsl`, its launcher here in `src/kernels/<op>.rs` (bind
//! layout, shape checks, workgroup count) and, in the same file, the op's
//! plain-Rust CPU reference `<op>_cpu` (small, obvious, slow; the executable
//! definition of what the kernel must compute). Tests in `tests/kernels/`.
//!
//! Conventions shared by every op:
//! - tensors are row-major `f32` (indices `u32`), flattened; a leading batch
//!   dimension `b` (1 or 2: the two clouds) where an op needs one;
//! - coordinates are `[n][3]` (x, y, z); squared distances are computed in
//!   f32 as `dx*dx + dy*dy + dz*dz` with `d = source - query`;
//! - index lists are local to their batch entry (0..n of that cloud);
//! - ties in distance go to the lower index.
//!
//! Launchers return a [`crate::gpu::Step`]: built once, replayed every run.

pub mod attention;
pub mod elementwise;
pub mod fps;
pub mod gather;
pub mod interp3;
pub mod knn;
pub mod matmul;
pub mod maxpool;
pub mod op;
pub mod pair_linear;
pub mod slice;

use crate::gpu::ShaderEntry;

/// Every shader entry point the kernels launch (checked against the WGSL by `tests/shaders.rs`).
pub const ENTRIES: &[&ShaderEntry] = &[
    &attention::ENTRY,
    &elementwise::ADD,
    &elementwise::COPY_CHANNELS,
    &fps::ENTRY,
    &gather::ENTRY,
    &interp3::ENTRY,
    &knn::ENTRY,
    &matmul::MATMUL,
    &matmul::MATMUL_MAXPOOL,
    &maxpool::ENTRY,
    &pair_linear::ENTRY,
];

/// Storage buffers the widest kernel binds at once: what a device must offer.
pub const STORAGE_BUFFERS: u32 = {
    let mut widest = 0;
    let mut i = 0;
    while i < ENTRIES.len() {
        if ENTRIES[i].storage_buffers() > widest {
            widest = ENTRIES[i].storage_buffers();
        }
        i += 1;
    }
    widest
};

/// Squared distance as every kernel computes it (f32, unfused, fixed order).
#[inline]
pub fn dist2(a: &[f32], b: &[f32]) -> f32 {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    let dz = b[2] - a[2];
    dx * dx + dy * dy + dz * dz
}
