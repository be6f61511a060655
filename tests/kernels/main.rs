//! Every kernel against its CPU reference on lavapipe (or whatever adapter
//! `HALFLOW_ADAPTER` picks). One `Gpu` for the whole binary.

use std::sync::OnceLock;

use halflow::gpu::{Gpu, GpuOptions};
use halflow::rng::SplitMix64;

mod attention;
mod elementwise;
mod faults;
mod fps;
mod gather;
mod interp3;
mod knn;
mod matmul;
mod maxpool;
mod pair_linear;
mod pair_mlp_pool;

pub fn gpu() -> &'static Gpu {
    static GPU: OnceLock<Gpu> = OnceLock::new();
    GPU.get_or_init(|| {
        let opts = GpuOptions { timeout: std::time::Duration::from_secs(300), ..Default::default() };
        let gpu = Gpu::new(&opts).expect("a GPU adapter (install lavapipe: see README)");
        eprintln!("kernel tests on {}", gpu.describe());
        gpu
    })
}

/// A second device on the same adapter with subgroup kernels off: the
/// portable kernels, which real GPUs of other subgroup sizes run. Kernels
/// with both variants are checked to agree bit for bit.
pub fn portable_gpu() -> &'static Gpu {
    static GPU: OnceLock<Gpu> = OnceLock::new();
    GPU.get_or_init(|| {
        let opts = GpuOptions { timeout: std::time::Duration::from_secs(300), subgroups: false, ..Default::default() };
        Gpu::new(&opts).expect("a GPU adapter (install lavapipe: see README)")
    })
}

/// A third device on the same adapter with subgroup kernels on but operands
/// in storage buffers only: the kernels of `HALFLOW_NO_TEXTURES=1`, and of
/// shapes the texture kernels do not take.
pub fn buffer_gpu() -> &'static Gpu {
    static GPU: OnceLock<Gpu> = OnceLock::new();
    GPU.get_or_init(|| {
        let opts = GpuOptions { timeout: std::time::Duration::from_secs(300), textures: false, ..Default::default() };
        Gpu::new(&opts).expect("a GPU adapter (install lavapipe: see README)")
    })
}

/// Uniform values in [lo, hi) from a seeded generator.
pub fn random_f32(seed: u64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    let mut r = SplitMix64::new(seed);
    (0..n).map(|_| lo + (hi - lo) * r.next_f64() as f32).collect()
}

pub fn random_idx(seed: u64, n: usize, below: u32) -> Vec<u32> {
    let mut r = SplitMix64::new(seed);
    (0..n).map(|_| r.below(below as u64) as u32).collect()
}

/// Largest absolute difference, asserting equal lengths.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}
