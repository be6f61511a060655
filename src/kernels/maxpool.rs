//! `maxpool`: maximum over the neighbour axis. `x [g][k][c]` → `[g][c]`.

use wgpu::Buffer;

use crate::gpu::{elements, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/maxpool.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/maxpool.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY];

crate::params_struct!(Params { g, k, c, _pad });

/// One invocation per `[g][c]` output.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "maxpool",
    source: SHADER,
    entry: "main",
    bindings: &[Binding::read("x"), Binding::write("out")],
    params: Params::LAYOUT,
    workgroup: Some(64),
    trusted: false,
};

/// GPU launcher: `x [g][k][c]` → `out [g][c]`.
pub fn maxpool(gpu: &Gpu, g: u32, k: u32, c: u32, x: &Buffer, out: &Buffer) -> Result<Step> {
    if g == 0 || k == 0 || c == 0 {
        return Err(Error::invalid(format!("maxpool: empty shape g={g} k={k} c={c}")));
    }
    Launch::new(gpu, &ENTRY, "maxpool")
        .bind(x, elements("maxpool", &[g as u64, k as u64, c as u64])?)
        .bind(out, g as u64 * c as u64)
        .params(&Params { g, k, c, _pad: 0 })
        .invocations(g as u64 * c as u64)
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
