//! `gather`: rows of a per-point tensor picked by an index list, optionally
//! minus a per-query centre (relative offsets of a neighbourhood).
//!
//! `src [b][ns][c]`, `idx [b][nq][k]` (local to batch b), optional
//! `center [b][nq][c]`; `out[b][q][j][:] = src[b][idx[b][q][j]][:] - center[b][q][:]`.
//! With `k = 1` this is a plain row gather (sampled points, FPS results).

use wgpu::Buffer;

use super::check_len;
use crate::gpu::{groups_1d, Gpu, Step};
use crate::Result;

pub const SHADER: &str = include_str!("../../shaders/gather.wgsl");

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GatherShape {
    pub batch: u32,
    pub ns: u32,
    pub nq: u32,
    pub k: u32,
    pub c: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    batch: u32,
    ns: u32,
    nq: u32,
    k: u32,
    c: u32,
    has_center: u32,
    _pad: [u32; 2],
}

pub fn gather(gpu: &Gpu, s: GatherShape, src: &Buffer, idx: &Buffer, center: Option<&Buffer>, out: &Buffer) -> Result<Step> {
    let (b, ns, nq, k, c) = (s.batch as u64, s.ns as u64, s.nq as u64, s.k as u64, s.c as u64);
    check_len("gather src", src, b * ns * c)?;
    check_len("gather idx", idx, b * nq * k)?;
    check_len("gather out", out, b * nq * k * c)?;
    if let Some(cen) = center {
        check_len("gather center", cen, b * nq * c)?;
    }
    let params = Params { batch: s.batch, ns: s.ns, nq: s.nq, k: s.k, c: s.c, has_center: center.is_some() as u32, _pad: [0; 2] };
    let pipeline = gpu.pipeline("gather", SHADER, "main", &[])?;
    // The shader always binds a centre buffer; without one, `src` stands in (never read).
    let cen = center.unwrap_or(src);
    let total = (b * nq * k * c) as u32;
    Ok(Step::new(gpu, "gather", pipeline, &[src, idx, cen, out], Some(bytemuck::bytes_of(&params)), groups_1d(total, 256)))
}

/// CPU reference.
pub fn gather_cpu(s: GatherShape, src: &[f32], idx: &[u32], center: Option<&[f32]>) -> Vec<f32> {
    let (ns, nq, k, c) = (s.ns as usize, s.nq as usize, s.k as usize, s.c as usize);
    let mut out = Vec::with_capacity(s.batch as usize * nq * k * c);
    for b in 0..s.batch as usize {
        for q in 0..nq {
            for j in 0..k {
                let row = idx[(b * nq + q) * k + j] as usize;
                for ch in 0..c {
                    let v = src[(b * ns + row) * c + ch];
                    let sub = center.map_or(0.0, |cen| cen[(b * nq + q) * c + ch]);
                    out.push(v - sub);
                }
            }
        }
    }
    out
}
