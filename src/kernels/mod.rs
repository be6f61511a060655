//! Compute kernels. An op is one module, `src/kernels/<op>.rs`, beside its
//! shader `shaders/<op>.wgsl`. The module owns:
//! - the host side of the shader interface ([`ShaderEntry`]: bindings,
//!   params layout, workgroup size; `tests/shaders.rs` checks it against the
//!   WGSL with naga);
//! - its launcher (through [`crate::gpu::Launch`], which does every
//!   length, overflow and limit check);
//! - its plain-Rust CPU reference `<op>_cpu` (small, obvious, slow; the
//!   executable definition of what the kernel must compute);
//! - its graph op (an [`op::Op`]: inputs, outputs, shapes, CPU run, launch,
//!   weight packing), through which the IR and both executors reach it.
//!
//! Tests in `tests/kernels/`.
//!
//! Conventions shared by every op:
//! - tensors are row-major `f32` (indices `u32`), flattened; a leading batch
//!   dimension `b` (1 or 2: the two clouds) where an op needs one;
//! - coordinates are `[n][3]` (x, y, z); squared distances are computed in
//!   f32 as `dx*dx + dy*dy + dz*dz` with `d = source - query`;
//! - index lists are local to their batch entry (0..n of that cloud);
//! - ties in distance go to the lower index.
//!
//! Launchers return a [`crate::gpu::Step`] (knn: its launches in order):
//! built once, replayed every run.

pub mod op;
pub mod slice;

use crate::gpu::ShaderEntry;

/// Declares the kernel modules and collects each one's `ENTRIES` (its
/// shader entry points): adding an op is one line here.
macro_rules! kernels {
    ($($module:ident),* $(,)?) => {
        $(pub mod $module;)*
        /// Every shader entry point the kernels launch, by module (checked
        /// against the WGSL by `tests/shaders.rs`).
        pub const ENTRIES: &[&[&ShaderEntry]] = &[$($module::ENTRIES),*];
    };
}

kernels!(attention, elementwise, fps, gather, interp3, knn, knn_grid, matmul, maxpool, pair_linear, pair_mlp_pool);

/// Storage buffers the widest kernel binds at once: what a device must offer.
pub const STORAGE_BUFFERS: u32 = {
    let mut widest = 0;
    let mut m = 0;
    while m < ENTRIES.len() {
        let mut i = 0;
        while i < ENTRIES[m].len() {
            if ENTRIES[m][i].storage_buffers() > widest {
                widest = ENTRIES[m][i].storage_buffers();
            }
            i += 1;
        }
        m += 1;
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
