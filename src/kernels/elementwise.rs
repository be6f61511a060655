//! `elementwise`: `add` (warping: xyz + flow) and `copy_channels` (writing one
//! part of a channel concatenation into its slice of the destination).

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The WGSL source (`shaders/elementwise.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/elementwise.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ADD, &COPY_CHANNELS, &COPY_CHANNELS4];

crate::params_struct!(Params { n, cs, cd, offset });

/// `out[i] = a[i] + b[i]`.
pub const ADD: ShaderEntry = ShaderEntry {
    shader: "elementwise",
    source: SHADER,
    entry: "add",
    bindings: &[Binding::read("a"), Binding::read("b"), Binding::write("out")],
    params: Params::LAYOUT,
    workgroup: Some(256),
    trusted: false,
};

/// `dst[r][offset + ch] = src[r][ch]`, one channel at a time.
pub const COPY_CHANNELS: ShaderEntry = ShaderEntry {
    shader: "elementwise",
    source: SHADER,
    entry: "copy_channels",
    bindings: &[Binding::read("src"), Binding::write("dst")],
    params: Params::LAYOUT,
    workgroup: Some(256),
    trusted: false,
};

/// `copy_channels` four channels at a time (cs, cd and offset multiples of 4).
pub const COPY_CHANNELS4: ShaderEntry = ShaderEntry {
    shader: "elementwise",
    source: SHADER,
    entry: "copy_channels4",
    bindings: &[Binding::read("src4"), Binding::write("dst4")],
    params: Params::LAYOUT,
    workgroup: Some(256),
    trusted: false,
};

/// GPU `out[i] = a[i] + b[i]` for `i < n` (`out` may not alias `a` or `b`).
pub fn add(gpu: &Gpu, a: &Buffer, b: &Buffer, out: &Buffer, n: u32) -> Result<Step> {
    Launch::new(gpu, &ADD, "add")
        .bind(a, n as u64)
        .bind(b, n as u64)
        .bind(out, n as u64)
        .params(&Params { n, ..Default::default() })
        .invocations(n as u64)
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
    let n = rows as u64 * cd as u64;
    u32::try_from(n).map_err(|_| Error::invalid(format!("copy_channels: {rows} x {cd} too large")))?;
    let (entry, params) = if [cs, cd, offset].iter().all(|v| v.is_multiple_of(4)) {
        (&COPY_CHANNELS4, Params { n: rows, cs: cs / 4, cd: cd / 4, offset: offset / 4 })
    } else {
        (&COPY_CHANNELS, Params { n: rows, cs, cd, offset })
    };
    Launch::new(gpu, entry, "copy_channels")
        .bind(src, rows as u64 * cs as u64)
        .bind(dst, n)
        .params(&params)
        .invocations(rows as u64)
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

/// Graph op: `out [n] = a + b`.
#[derive(Clone, Debug)]
pub struct Add {
    /// First summand.
    pub a: TensorId,
    /// Second summand.
    pub b: TensorId,
    /// The sum.
    pub out: TensorId,
    /// Elements.
    pub n: usize,
}

impl Op for Add {
    fn name(&self) -> &'static str {
        "add"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.a, self.n), (self.b, self.n)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.n)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        Ok(vec![(self.out, Value::F32(add_cpu(&v.get(self.a).f32()[..self.n], &v.get(self.b).f32()[..self.n])))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let step = add(gpu, b.get(self.a), b.get(self.b), b.get(self.out), to_u32("add", "n", self.n)?)?;
        Ok(vec![Action::Kernel(step)])
    }
}

/// Graph op: channel concatenation of `parts` (`(tensor, channels)`, each `[rows][channels]`).
#[derive(Clone, Debug)]
pub struct Concat {
    /// `(tensor, channels)` in output channel order.
    pub parts: Vec<(TensorId, usize)>,
    /// `[rows][Σ channels]`.
    pub out: TensorId,
    /// Rows of every part.
    pub rows: usize,
}

impl Concat {
    fn channels(&self) -> usize {
        self.parts.iter().map(|p| p.1).sum()
    }
    /// Each part with its channel offset in the output.
    fn placed(&self) -> impl Iterator<Item = (TensorId, usize, usize)> + '_ {
        self.parts.iter().scan(0, |offset, &(t, cs)| {
            *offset += cs;
            Some((t, cs, *offset - cs))
        })
    }
}

impl Op for Concat {
    fn name(&self) -> &'static str {
        "concat"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        self.parts.iter().map(|&(t, c)| (t, self.rows * c)).collect()
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.rows * self.channels())]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let cd = self.channels();
        let mut dst = vec![0f32; self.rows * cd];
        for (t, cs, offset) in self.placed() {
            copy_channels_cpu(v.get(t).f32(), &mut dst, self.rows, cs, cd, offset);
        }
        Ok(vec![(self.out, Value::F32(dst))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let (rows, cd) = (to_u32("concat", "rows", self.rows)?, to_u32("concat", "channels", self.channels())?);
        self.placed()
            .map(|(t, cs, offset)| {
                let step = copy_channels(gpu, b.get(t), b.get(self.out), rows, cs as u32, cd, offset as u32)?;
                Ok(Action::Kernel(step))
            })
            .collect()
    }
}
