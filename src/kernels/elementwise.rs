//! `elementwise`: `add` (warping: xyz + flow) and `copy_channels` (writing one
//! part of a channel concatenation into its slice of the destination).

use wgpu::Buffer;

use super::check_len;
use crate::gpu::{groups_1d, Gpu, Step};
use crate::{Error, Result};

pub const SHADER: &str = include_str!("../../shaders/elementwise.wgsl");

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    n: u32,
    cs: u32,
    cd: u32,
    offset: u32,
}

/// GPU `out[i] = a[i] + b[i]` for `i < n` (`out` may not alias `a` or `b`).
pub fn add(gpu: &Gpu, a: &Buffer, b: &Buffer, out: &Buffer, n: u32) -> Result<Step> {
    check_len("add a", a, n as u64)?;
    check_len("add b", b, n as u64)?;
    check_len("add out", out, n as u64)?;
    let params = Params { n, cs: 0, cd: 0, offset: 0 };
    let pipeline = gpu.pipeline("elementwise", SHADER, "add", &[])?;
    Ok(Step::new(gpu, "add", pipeline, &[a, b, out], Some(bytemuck::bytes_of(&params)), groups_1d(n, 256)))
}

/// GPU `dst[r][offset + ch] = src[r][ch]` for `src [rows][cs]`, `dst [rows][cd]`;
/// the other channels of `dst` are left as they are.
pub fn copy_channels(gpu: &Gpu, src: &Buffer, dst: &Buffer, rows: u32, cs: u32, cd: u32, offset: u32) -> Result<Step> {
    if cs == 0 || offset as u64 + cs as u64 > cd as u64 {
        return Err(Error::invalid(format!(
            "copy_channels: channels {offset}..{} do not fit in {cd}",
            offset as u64 + cs as u64
        )));
    }
    let n = rows as u64 * cs as u64;
    check_len("copy_channels src", src, n)?;
    check_len("copy_channels dst", dst, rows as u64 * cd as u64)?;
    let n = u32::try_from(n).map_err(|_| Error::invalid(format!("copy_channels: {rows} x {cs} too large")))?;
    let params = Params { n, cs, cd, offset };
    let pipeline = gpu.pipeline("elementwise", SHADER, "copy_channels", &[])?;
    Ok(Step::new(gpu, "copy_channels", pipeline, &[src, dst], Some(bytemuck::bytes_of(&params)), groups_1d(n, 256)))
}

/// CPU reference of `add`: `out = a + b`.
pub fn add_cpu(a: &[f32], b: &[f32]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// CPU reference of `copy_channels`: `dst[r][offset + ch] = src[r][ch]` for
/// `src [rows][cs]`, `dst [rows][cd]`.
pub fn copy_channels_cpu(src: &[f32], dst: &mut [f32], rows: usize, cs: usize, cd: usize, offset: usize) {
    for r in 0..rows {
        dst[r * cd + offset..r * cd + offset + cs].copy_from_slice(&src[r * cs..(r + 1) * cs]);
    }
}
