//! `fps`: farthest point sampling, batched over clouds.
//!
//! `xyz [b][n][3]` → `idx [b][m]`: start at index 0, then repeatedly take the
//! point whose squared distance to the chosen set is largest (the lower index
//! on ties). Requires `1 <= m <= n`; the GPU kernel also `n <= 8192`.
//!
//! GPU: one workgroup of 256 invocations per cloud (clouds run in parallel),
//! two barriers per sampled point. Loop iterations per invocation are at most
//! `(m - 1) * 17` (34,799 for 8192 -> 2048), under Mesa 22.3's silent 65,535 cut.
//! Where subgroups are 8 wide and loops unbounded (lavapipe on Mesa 25), one
//! subgroup per cloud and no barrier instead (`fps_subgroup.wgsl`); the same
//! picks. That kernel reads the points as vec4s from a padded copy (made by
//! `copy_channels` into a device scratch buffer just before): lavapipe loads
//! a storage buffer lane by lane with a bounds check each, so one 16-byte
//! load per point beats three 4-byte ones.

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{Action, Binding, Gpu, Launch, ShaderEntry, Step};
use crate::{Error, Result};

/// The workgroup kernel's WGSL source (`shaders/fps.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/fps.wgsl");
/// The subgroup kernel's WGSL source (`shaders/fps_subgroup.wgsl`).
pub const SUBGROUP_SHADER: &str = include_str!("../../shaders/fps_subgroup.wgsl");

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[&ENTRY, &SUBGROUP_ENTRY];

/// The subgroup size `fps_subgroup.wgsl` is written for.
pub const SUBGROUP_LANES: u32 = 8;

/// Invocations of the one workgroup per cloud (fixed in the shader: its
/// workgroup arrays are this long; `tests/shaders.rs` checks the two agree).
pub const FPS_WORKGROUP: u32 = 256;

/// One workgroup of [`FPS_WORKGROUP`] invocations per cloud.
pub const ENTRY: ShaderEntry = ShaderEntry {
    shader: "fps",
    source: SHADER,
    entry: "main",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: None,
    trusted: false,
};

const BINDINGS: &[Binding] = &[Binding::read("xyz"), Binding::write("idx")];
const SUBGROUP_BINDINGS: &[Binding] = &[Binding::read("xyz4"), Binding::write("idx")];
/// The device scratch buffer of the padded points (`[b][n][4]`, the fourth unused).
const XYZ4_SCRATCH: &str = "fps.xyz4";

/// One subgroup of [`SUBGROUP_LANES`] per cloud, no barriers (see [`subgroup_kernel`]).
pub const SUBGROUP_ENTRY: ShaderEntry = ShaderEntry {
    shader: "fps_subgroup",
    source: SUBGROUP_SHADER,
    entry: "main",
    bindings: SUBGROUP_BINDINGS,
    params: Params::LAYOUT,
    workgroup: None,
    trusted: false,
};

/// Whether `gpu` runs `fps_subgroup.wgsl` (its loops pass 65,535 iterations,
/// its distances take 32 KiB of workgroup memory).
pub fn subgroup_kernel(gpu: &Gpu) -> bool {
    gpu.subgroup_size == Some(SUBGROUP_LANES)
        && gpu.long_loops()
        && gpu.limits.max_compute_workgroup_storage_size >= FPS_MAX_POINTS * 4
}

/// Most points one cloud may have on the GPU: 256 invocations x 32 points each.
pub const FPS_MAX_POINTS: u32 = 8192;

/// Sizes of one [`fps`] launch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FpsShape {
    /// Clouds.
    pub batch: u32,
    /// Points per cloud.
    pub n: u32,
    /// Points to sample per cloud.
    pub m: u32,
}

crate::params_struct!(Params { n, m, _pad0, _pad1 });

/// Farthest point sampling of `xyz [b][n][3]` into `idx [b][m]` (u32, local
/// to each cloud): the steps to run in order (the subgroup kernel's first
/// pads the points to vec4s).
pub fn fps(gpu: &Gpu, s: FpsShape, xyz: &Buffer, idx: &Buffer) -> Result<Vec<Step>> {
    if s.m == 0 || s.m > s.n {
        return Err(Error::invalid(format!("fps: cannot sample {} of {} points", s.m, s.n)));
    }
    if s.n > FPS_MAX_POINTS {
        return Err(Error::invalid(format!("fps: {} points per cloud, the GPU kernel takes at most {FPS_MAX_POINTS}", s.n)));
    }
    if s.batch == 0 {
        return Err(Error::invalid("fps: batch of 0 clouds"));
    }
    let (b, n, m) = (s.batch as u64, s.n as u64, s.m as u64);
    let params = Params { n: s.n, m: s.m, ..Default::default() };
    if subgroup_kernel(gpu) {
        // Checked here, not only by the copy's binding, so the error names this op.
        if xyz.size() < b * n * 12 {
            return Err(Error::invalid(format!("fps xyz: buffer of {} bytes, need {} ({} elements)", xyz.size(), b * n * 12, b * n * 3)));
        }
        let xyz4 = gpu.scratch(XYZ4_SCRATCH, b * n * 16)?;
        let pad = super::elementwise::copy_channels(gpu, xyz, &xyz4, s.batch * s.n, 3, 4, 0)?;
        let launch = Launch::new(gpu, &SUBGROUP_ENTRY, "fps").bind(&xyz4, b * n * 4).bind(idx, b * m).params(&params);
        return Ok(vec![pad, launch.workgroups([s.batch, 1, 1])?]);
    }
    // Groups of 4 owned points per invocation; a constant lets the driver unroll.
    let chunks = s.n.div_ceil(FPS_WORKGROUP).div_ceil(4);
    let launch = Launch::new(gpu, &ENTRY, "fps").bind(xyz, b * n * 3).bind(idx, b * m).params(&params);
    Ok(vec![launch.constant("CHUNKS", chunks as f64).workgroups([s.batch, 1, 1])?])
}

/// CPU reference.
pub fn fps_cpu(xyz: &[f32], batch: usize, n: usize, m: usize) -> Result<Vec<u32>> {
    if m == 0 || m > n {
        return Err(Error::invalid(format!("fps: cannot sample {m} of {n} points")));
    }
    let mut out = Vec::with_capacity(batch * m);
    for b in 0..batch {
        let pts = &xyz[b * n * 3..(b + 1) * n * 3];
        let mut best = vec![f32::INFINITY; n];
        let mut last = 0usize;
        out.push(0);
        for _ in 1..m {
            let mut arg = 0usize;
            let mut far = -1.0f32;
            for j in 0..n {
                let d = super::dist2(&pts[last * 3..last * 3 + 3], &pts[j * 3..j * 3 + 3]);
                if d < best[j] {
                    best[j] = d;
                }
                if best[j] > far {
                    far = best[j];
                    arg = j;
                }
            }
            last = arg;
            out.push(arg as u32);
        }
    }
    Ok(out)
}

/// Graph op: `idx [batch][m]` (u32) = FPS of `xyz [batch][n][3]`.
#[derive(Clone, Debug)]
pub struct Fps {
    /// `[batch][n][3]` points.
    pub xyz: TensorId,
    /// `[batch][m]` sampled indices (u32, local to each cloud).
    pub out: TensorId,
    /// Clouds.
    pub batch: usize,
    /// Points per cloud.
    pub n: usize,
    /// Points sampled per cloud.
    pub m: usize,
}

impl Op for Fps {
    fn name(&self) -> &'static str {
        "fps"
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.xyz, self.batch * self.n * 3)]
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.batch * self.m)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        Ok(vec![(self.out, Value::U32(fps_cpu(v.get(self.xyz).f32(), self.batch, self.n, self.m)?))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let shape = FpsShape {
            batch: to_u32("fps", "batch", self.batch)?,
            n: to_u32("fps", "n", self.n)?,
            m: to_u32("fps", "m", self.m)?,
        };
        Ok(fps(gpu, shape, b.get(self.xyz), b.get(self.out))?.into_iter().map(Action::Kernel).collect())
    }
    fn reserve_scratch(&self, gpu: &Gpu) -> Result<()> {
        if subgroup_kernel(gpu) {
            gpu.scratch(XYZ4_SCRATCH, (self.batch * self.n * 16) as u64)?;
        }
        Ok(())
    }
}
