//! `maxpool`: maximum over the neighbour axis. `x [g][k][c]` → `[g][c]`.

use wgpu::Buffer;

use super::check_len;
use crate::gpu::{groups_1d, Gpu, Step};
use crate::{Error, Result};

pub const SHADER: &str = include_str!("../../shaders/maxpool.wgsl");

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    g: u32,
    k: u32,
    c: u32,
    _pad: u32,
}

/// GPU launcher: `x [g][k][c]` → `out [g][c]`.
pub fn maxpool(gpu: &Gpu, g: u32, k: u32, c: u32, x: &Buffer, out: &Buffer) -> Result<Step> {
    if g == 0 || k == 0 || c == 0 {
        return Err(Error::invalid(format!("maxpool: empty shape g={g} k={k} c={c}")));
    }
    check_len("maxpool x", x, g as u64 * k as u64 * c as u64)?;
    check_len("maxpool out", out, g as u64 * c as u64)?;
    let params = Params { g, k, c, _pad: 0 };
    let pipeline = gpu.pipeline("maxpool", SHADER, "main", &[])?;
    Ok(Step::new(gpu, "maxpool", pipeline, &[x, out], Some(bytemuck::bytes_of(&params)), groups_1d(g * c, 64)))
}

/// CPU reference.
pub fn maxpool_cpu(x: &[f32], g: usize, k: usize, c: usize) -> Vec<f32> {
    let mut out = vec![f32::NEG_INFINITY; g * c];
    for gi in 0..g {
        for j in 0..k {
            for ch in 0..c {
                let v = x[(gi * k + j) * c + ch];
                let o = &mut out[gi * c + ch];
                if v > *o {
                    *o = v;
                }
            }
        }
    }
    out
}
