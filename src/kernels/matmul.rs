//! `matmul`: one shared-MLP layer, `y = act(x W + bias)` (BatchNorm folded
//! into W and bias at load time).
//!
//! `x [rows][cin]`, `w [cin][cout]` (row = input channel), `bias [cout]`
//! (optional) → `y [rows][cout]`; `relu` selects the activation.
//!
//! The GPU launcher takes W in the packed layout of [`pack_weights`]:
//! `[cin][cout4]` with `cout4 = cout` rounded up to a multiple of 4 and zero
//! padding, so the shader reads whole `vec4` rows. Pack once at load time;
//! in a graph, W is uploaded straight into a flat texture where the texture
//! kernel runs ([`Variant::Texture`]), else into a buffer.

use wgpu::Buffer;

use super::op::{DeviceTensors, Op, TensorId, Tensors, Value, to_u32};
use crate::gpu::{Action, Binding, FlatTexture, Gpu, Launch, ShaderEntry};
use crate::{Error, Result};

/// The shared part, then the portable tail (register blocks).
pub const SHADER: &str = concat!(include_str!("../../shaders/matmul.wgsl"), include_str!("../../shaders/matmul_blocks.wgsl"));
/// The same products for subgroups of [`SUBGROUP_LANES`] invocations (x shared by shuffles).
pub const SUBGROUP_SHADER: &str = concat!(
    include_str!("../../shaders/matmul.wgsl"),
    include_str!("../../shaders/matmul_subgroup.wgsl"),
    include_str!("../../shaders/matmul_tiles.wgsl")
);
/// The subgroup products with x and W read from flat textures ([`crate::gpu::FlatTexture`]).
pub const TEXTURE_SHADER: &str = concat!(
    include_str!("../../shaders/matmul.wgsl"),
    include_str!("../../shaders/matmul_texture.wgsl"),
    include_str!("../../shaders/matmul_tiles.wgsl")
);

/// This module's shader entry points (see [`super::ENTRIES`]).
pub const ENTRIES: &[&ShaderEntry] = &[
    &MATMUL,
    &MATMUL_MAXPOOL,
    &MATMUL_SUBGROUP,
    &MATMUL_MAXPOOL_SUBGROUP,
    &MATMUL_TEXTURE,
    &MATMUL_MAXPOOL_TEXTURE,
];

/// The subgroup size `matmul_subgroup.wgsl` is written for: one lane per
/// vec4 column of an 8-column tile.
pub const SUBGROUP_LANES: u32 = 8;
/// Most rows one subgroup tile holds: the buffer kernel (its private arrays),
/// and the texture kernel, whose W texel fetches (calls into lavapipe's
/// sampling code) 32 rows share: 1.05-1.15x over 16 rows on the network's
/// shapes, alternated in one `cargo bench` run.
const SUBGROUP_MAX_ROWS: u32 = 16;
const TEXTURE_MAX_ROWS: u32 = 32;

/// The device-wide scratch texture x is copied into for the texture kernel.
const X_TEXTURE: &str = "matmul.x";

/// Rows and output channels one shader invocation computes (register block).
const BLOCK_ROWS: u32 = 4;
const BLOCK_COLS: u32 = 8;
const WORKGROUP: u32 = 64;

/// Sizes and activation of one [`matmul`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MatmulShape {
    /// Rows of x and y.
    pub rows: u32,
    /// Input channels.
    pub cin: u32,
    /// Output channels.
    pub cout: u32,
    /// ReLU after the bias (else linear).
    pub relu: bool,
}

crate::params_struct!(Params { rows, cin, cout, cout4, col_blocks, has_bias, k, groups });

const BINDINGS: &[Binding] = &[Binding::read("x"), Binding::read("w"), Binding::read("bias"), Binding::write("y")];
const TEXTURE_BINDINGS: &[Binding] =
    &[Binding::texture("x"), Binding::texture("w"), Binding::read("bias"), Binding::write("y")];

/// The portable kernel (register blocks).
pub const MATMUL: ShaderEntry = ShaderEntry {
    shader: "matmul",
    source: SHADER,
    entry: "main",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: false,
};

/// The portable kernel with the max over row groups fused in.
pub const MATMUL_MAXPOOL: ShaderEntry = ShaderEntry {
    shader: "matmul",
    source: SHADER,
    entry: "matmul_maxpool",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: false,
};

// Trusted: every index is clamped to rows / cin / cout4 (checked against the
// buffers by `Launch::bind`), the private arrays are indexed below ROWS <= 16
// (set by `launch`; 32 and 32-long arrays for the texture kernel), and every
// loop is bounded by cin, k or ROWS. Naga's loop bounding is dropped because
// it kept LLVM from unrolling the compact loop of the prototype this kernel
// follows (WGPU-NOTES); it was not timed with and without here, and
// lavapipe's asm still shows the k-step loop.
/// The subgroup kernel ([`SUBGROUP_SHADER`]).
pub const MATMUL_SUBGROUP: ShaderEntry = ShaderEntry {
    shader: "matmul_subgroup",
    source: SUBGROUP_SHADER,
    entry: "main",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: true,
};

/// The subgroup kernel with the max over row groups fused in.
pub const MATMUL_MAXPOOL_SUBGROUP: ShaderEntry = ShaderEntry {
    shader: "matmul_subgroup",
    source: SUBGROUP_SHADER,
    entry: "matmul_maxpool",
    bindings: BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: true,
};

// Trusted as the subgroup entries: every texel index is clamped to rows / cin4
// / cout4, inside the textures the launcher binds (checked by `bind_texture`).
/// The texture kernel ([`TEXTURE_SHADER`]).
pub const MATMUL_TEXTURE: ShaderEntry = ShaderEntry {
    shader: "matmul_texture",
    source: TEXTURE_SHADER,
    entry: "main",
    bindings: TEXTURE_BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: true,
};

/// The texture kernel with the max over row groups fused in.
pub const MATMUL_MAXPOOL_TEXTURE: ShaderEntry = ShaderEntry {
    shader: "matmul_texture",
    source: TEXTURE_SHADER,
    entry: "matmul_maxpool",
    bindings: TEXTURE_BINDINGS,
    params: Params::LAYOUT,
    workgroup: Some(WORKGROUP),
    trusted: true,
};

/// `cout` rounded up to a multiple of 4: the packed row length.
pub fn padded_cout(cout: usize) -> usize {
    cout.next_multiple_of(4)
}

/// Elements of the packed weight buffer for a `cin x cout` layer.
pub fn packed_len(cin: usize, cout: usize) -> usize {
    cin * padded_cout(cout)
}

/// Repacks row-major `w [cin][cout]` to `[cin][padded_cout(cout)]` (zero padded),
/// the layout [`matmul`] reads.
pub fn pack_weights(w: &[f32], cin: usize, cout: usize) -> Vec<f32> {
    assert_eq!(w.len(), cin * cout, "pack_weights: w has {} values, cin x cout = {}", w.len(), cin * cout);
    let c4 = padded_cout(cout);
    let mut out = vec![0f32; cin * c4];
    for i in 0..cin {
        out[i * c4..i * c4 + cout].copy_from_slice(&w[i * cout..(i + 1) * cout]);
    }
    out
}

/// Packed weights ([`pack_weights`]) on the device: a storage buffer, or a
/// flat texture of the same values (what a graph uploads for the texture
/// kernel). A buffer given to the texture kernel is copied into a texture at
/// launch.
#[derive(Clone, Copy)]
pub enum Weights<'a> {
    /// Packed weights in a storage buffer.
    Buffer(&'a Buffer),
    /// Packed weights in a flat texture.
    Texture(&'a FlatTexture),
}

/// `y = act(x W + bias)` with `w_packed` from [`pack_weights`]. Any `rows`
/// (2-D dispatch past 65,535 workgroups), any `cin >= 1`, `cout >= 1`. The
/// actions: the kernel, after a copy of x into a flat texture where the
/// texture kernel runs (see [`Variant`]).
pub fn matmul(gpu: &Gpu, s: MatmulShape, x: &Buffer, w_packed: Weights, bias: Option<&Buffer>, y: &Buffer) -> Result<Vec<Action>> {
    launch(gpu, false, s, 1, x, w_packed, bias, y)
}

/// The rows of a `matmul` in groups of `k` consecutive rows, max-pooled per
/// group, without materialising the product: `y[g][o] = max_j act(x[g*k+j] W + bias)[o]`
/// for `x [groups*k][cin]` → `y [groups][cout]` (`s.rows` = groups * k).
pub fn matmul_maxpool(
    gpu: &Gpu,
    s: MatmulShape,
    k: u32,
    x: &Buffer,
    w_packed: Weights,
    bias: Option<&Buffer>,
    y: &Buffer,
) -> Result<Vec<Action>> {
    if k == 0 || !s.rows.is_multiple_of(k) {
        return Err(Error::invalid(format!("matmul_maxpool: {} rows are not whole groups of k = {k}", s.rows)));
    }
    launch(gpu, true, s, k, x, w_packed, bias, y)
}

/// Tile rows and groups per tile for `k`-row groups: a power-of-two `k` up to
/// half a tile of `max_rows` shares the tile with other groups (k = 8, 32
/// rows: 4 groups); else one group per subgroup in chunks of a power of two
/// rows, the largest that wastes under a quarter of the rows computed (k =
/// 24: 3 x 8). Other tile heights compile to much slower code on lavapipe
/// (24 rows ran 3x slower than 3 x 8 in `cargo bench --bench kernels_mlp`).
fn pooled_tile(k: u32, max_rows: u32) -> (u32, u32) {
    if k.is_power_of_two() && k <= max_rows / 2 {
        return (max_rows, max_rows / k);
    }
    let mut rows = max_rows;
    while rows > 8 && (k.div_ceil(rows) * rows - k) * 4 >= k.div_ceil(rows) * rows {
        rows /= 2;
    }
    (rows, 1)
}

/// Lanes of a subgroup that share rows (`COLS` in `matmul_tiles.wgsl`): 8, or
/// for a matmul narrower than 8 vec4 columns the power of two that covers
/// them, the other lanes taking other rows (16 channels: 2 sets of 4 lanes)
/// instead of repeating the last column.
fn lanes_per_row_set(pooled: bool, cout4: u32) -> u32 {
    if pooled {
        SUBGROUP_LANES
    } else {
        cout4.next_power_of_two().min(SUBGROUP_LANES)
    }
}

/// Which kernel runs a shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// `matmul_blocks.wgsl`: any device.
    Portable,
    /// `matmul_subgroup.wgsl`: subgroups of [`SUBGROUP_LANES`].
    Subgroup,
    /// `matmul_texture.wgsl`: the subgroup kernel with x and W in flat
    /// textures, where the device allows textures, `cin` is a multiple of 4
    /// and both fit.
    Texture,
}

/// The kernel [`matmul`] / [`matmul_maxpool`] run for `s` on `gpu`, the
/// workgroup grid of the subgroup kernels, and their tile rows and groups per
/// tile ([`pooled_tile`]).
fn variant(gpu: &Gpu, pooled: bool, s: MatmulShape, k: u32) -> (Variant, [u32; 3], (u32, u32)) {
    let cout4 = padded_cout(s.cout as usize) as u64 / 4;
    let texels = (s.rows as u64 * s.cin as u64 / 4).max(s.cin as u64 * cout4);
    let textures = gpu.textures && s.cin.is_multiple_of(4) && gpu.flat_texture_fits(texels);
    let max_rows = if textures { TEXTURE_MAX_ROWS } else { SUBGROUP_MAX_ROWS };
    // Subgroup path: row tiles (or groups) of WORKGROUP / 8 subgroups along x, column tiles along y.
    let (tile_rows, per_tile) = if pooled { pooled_tile(k, max_rows) } else { (max_rows, 1) };
    let cols = lanes_per_row_set(pooled, cout4 as u32);
    let row_items = if pooled { (s.rows / k).div_ceil(per_tile) } else { s.rows.div_ceil(tile_rows * (SUBGROUP_LANES / cols)) };
    let grid = [row_items.div_ceil(WORKGROUP / SUBGROUP_LANES), (cout4 as u32).div_ceil(cols), 1];
    let subgroups =
        gpu.subgroup_size == Some(SUBGROUP_LANES) && grid.iter().all(|&g| g <= gpu.limits.max_compute_workgroups_per_dimension);
    let v = match (subgroups, textures) {
        (false, _) => Variant::Portable,
        (true, true) => Variant::Texture,
        (true, false) => Variant::Subgroup,
    };
    (v, grid, (tile_rows, per_tile))
}

/// The kernel that runs shape `s` (the tests check every variant they reach).
pub fn variant_for(gpu: &Gpu, s: MatmulShape, pool_k: Option<u32>) -> Variant {
    variant(gpu, pool_k.is_some(), s, pool_k.unwrap_or(1)).0
}

#[allow(clippy::too_many_arguments)]
fn launch(
    gpu: &Gpu,
    pooled: bool,
    s: MatmulShape,
    k: u32,
    x: &Buffer,
    w_packed: Weights,
    bias: Option<&Buffer>,
    y: &Buffer,
) -> Result<Vec<Action>> {
    if s.rows == 0 || s.cin == 0 || s.cout == 0 {
        return Err(Error::invalid(format!("matmul: empty shape {s:?}")));
    }
    let (rows, cin, cout) = (s.rows as u64, s.cin as u64, s.cout as u64);
    let groups = s.rows / k;
    let cout4 = padded_cout(s.cout as usize) as u64 / 4;
    let (variant, subgroup_grid, (tile_rows, groups_per_tile)) = variant(gpu, pooled, s, k);
    let entry = match (variant, pooled) {
        (Variant::Texture, false) => &MATMUL_TEXTURE,
        (Variant::Texture, true) => &MATMUL_MAXPOOL_TEXTURE,
        (Variant::Subgroup, false) => &MATMUL_SUBGROUP,
        (Variant::Subgroup, true) => &MATMUL_MAXPOOL_SUBGROUP,
        (Variant::Portable, false) => &MATMUL,
        (Variant::Portable, true) => &MATMUL_MAXPOOL,
    };
    let col_blocks = if variant == Variant::Portable { cout4.div_ceil((BLOCK_COLS / 4) as u64) as u32 } else { subgroup_grid[1] };
    let params = Params {
        rows: s.rows,
        cin: s.cin,
        cout: s.cout,
        cout4: cout4 as u32,
        col_blocks,
        has_bias: bias.is_some() as u32,
        k,
        groups,
    };
    let label = if pooled { "matmul_maxpool" } else { "matmul" };
    let (x_texels, w_texels) = (rows * cin / 4, cin * cout4);
    let x_texture = match variant {
        Variant::Texture if x.size() < x_texels * 16 => {
            return Err(Error::invalid(format!("{label} x: buffer of {} bytes, need {}", x.size(), x_texels * 16)));
        }
        Variant::Texture => Some(gpu.scratch_texture(X_TEXTURE, x_texels)?),
        _ => None,
    };
    let w_copy;
    let launch = Launch::new(gpu, entry, label);
    let launch = match (&x_texture, w_packed) {
        (Some(xt), Weights::Texture(wt)) => launch.bind_texture(xt, x_texels).bind_texture(wt, w_texels),
        // W given as a buffer (tests, benches): copied into a texture of its own, once.
        (Some(_), Weights::Buffer(b)) if b.size() < w_texels * 16 => {
            return Err(Error::invalid(format!("{label} w: buffer of {} bytes, need {}", b.size(), w_texels * 16)));
        }
        (Some(xt), Weights::Buffer(b)) => {
            w_copy = gpu.flat_texture_of("matmul.w", b, w_texels)?;
            launch.bind_texture(xt, x_texels).bind_texture(&w_copy, w_texels)
        }
        (None, Weights::Buffer(w)) => launch.bind(x, rows * cin).bind(w, cin * cout4 * 4),
        (None, Weights::Texture(_)) => {
            return Err(Error::invalid(format!("{label}: weights in a texture, but {s:?} runs the {variant:?} kernel")));
        }
    };
    // Without a bias the shader never reads binding 2; x's buffer stands in
    // (read-only, as binding 0 where x is bound as a buffer).
    let launch = match bias {
        Some(b) => launch.bind(b, cout),
        None => launch.unused(x),
    };
    let launch = launch.bind(y, groups as u64 * cout).constant("RELU", s.relu as u32 as f64).params(&params);
    let step = if variant == Variant::Portable {
        // One invocation per 4 rows (matmul) or per group (matmul_maxpool) and column block.
        let row_items = if pooled { groups } else { s.rows.div_ceil(BLOCK_ROWS) };
        launch.invocations(row_items as u64 * col_blocks as u64)?
    } else {
        let launch = launch.constant("ROWS", tile_rows as f64).constant("COLS", lanes_per_row_set(pooled, cout4 as u32) as f64);
        let launch = if pooled { launch.constant("GROUPS_PER_TILE", groups_per_tile as f64) } else { launch };
        launch.workgroups(subgroup_grid)?
    };
    Ok(match x_texture {
        Some(xt) => vec![Action::ToTexture { src: x.clone(), dst: xt, texels: x_texels }, Action::Kernel(step)],
        None => vec![Action::Kernel(step)],
    })
}

/// CPU reference (f32 accumulation in input-channel order).
pub fn matmul_cpu(x: &[f32], w: &[f32], bias: Option<&[f32]>, rows: usize, cin: usize, cout: usize, relu: bool) -> Vec<f32> {
    let mut y = vec![0f32; rows * cout];
    for r in 0..rows {
        let out = &mut y[r * cout..(r + 1) * cout];
        if let Some(b) = bias {
            out.copy_from_slice(&b[..cout]);
        }
        for i in 0..cin {
            let xv = x[r * cin + i];
            let wrow = &w[i * cout..(i + 1) * cout];
            for (o, wv) in out.iter_mut().zip(wrow) {
                *o += xv * wv;
            }
        }
        if relu {
            for o in out.iter_mut() {
                *o = o.max(0.0);
            }
        }
    }
    y
}

#[allow(clippy::too_many_arguments)]
/// CPU reference of [`matmul_maxpool`]: the matmul, then the max over each group of `k` rows.
pub fn matmul_maxpool_cpu(
    x: &[f32],
    w: &[f32],
    bias: Option<&[f32]>,
    rows: usize,
    k: usize,
    cin: usize,
    cout: usize,
    relu: bool,
) -> Vec<f32> {
    super::maxpool::maxpool_cpu(&matmul_cpu(x, w, bias, rows, cin, cout, relu), rows / k, k, cout)
}

/// Graph op: `out [rows][cout] = act(x [rows][cin] w [cin][cout] + bias)`;
/// with `pool_k`, the max over each group of `pool_k` consecutive rows
/// instead (`out [rows / pool_k][cout]`, the product never written).
#[derive(Clone, Debug)]
pub struct Matmul {
    /// `[rows][cin]` input.
    pub x: TensorId,
    /// `[cin][cout]` weights, a constant (packed when uploaded).
    pub w: TensorId,
    /// `[cout]` bias, if any.
    pub bias: Option<TensorId>,
    /// `[rows][cout]`, or `[rows / pool_k][cout]` with `pool_k`.
    pub out: TensorId,
    /// Rows of x.
    pub rows: usize,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// ReLU after the bias (else linear).
    pub relu: bool,
    /// Max over groups of this many consecutive rows (neighbours).
    pub pool_k: Option<usize>,
}

impl Matmul {
    /// The kernels' 32-bit shape and group size, or an error naming the op.
    fn shape(&self) -> Result<(MatmulShape, Option<u32>)> {
        let name = self.name();
        let shape = MatmulShape {
            rows: to_u32(name, "rows", self.rows)?,
            cin: to_u32(name, "cin", self.cin)?,
            cout: to_u32(name, "cout", self.cout)?,
            relu: self.relu,
        };
        Ok((shape, self.pool_k.map(|k| to_u32(name, "k", k)).transpose()?))
    }

    /// Whether the launch runs [`Variant::Texture`] on `gpu`.
    fn texture_kernel(&self, gpu: &Gpu) -> bool {
        self.shape().is_ok_and(|(s, k)| k != Some(0) && variant_for(gpu, s, k) == Variant::Texture)
    }
}

impl Op for Matmul {
    fn name(&self) -> &'static str {
        if self.pool_k.is_some() {
            "matmul_maxpool"
        } else {
            "matmul"
        }
    }
    fn inputs(&self) -> Vec<(TensorId, usize)> {
        let mut v = vec![(self.x, self.rows * self.cin), (self.w, self.cin * self.cout)];
        v.extend(self.bias.map(|b| (b, self.cout)));
        v
    }
    fn outputs(&self) -> Vec<(TensorId, usize)> {
        vec![(self.out, self.rows / self.pool_k.unwrap_or(1).max(1) * self.cout)]
    }
    fn run_cpu(&self, v: &dyn Tensors<Value>) -> Result<Vec<(TensorId, Value)>> {
        let (x, w, b) = (v.get(self.x).f32(), v.get(self.w).f32(), self.bias.map(|b| v.get(b).f32()));
        let out = match self.pool_k {
            None => matmul_cpu(x, w, b, self.rows, self.cin, self.cout, self.relu),
            Some(k) => matmul_maxpool_cpu(x, w, b, self.rows, k, self.cin, self.cout, self.relu),
        };
        Ok(vec![(self.out, Value::F32(out))])
    }
    fn launch(&self, gpu: &Gpu, b: &dyn DeviceTensors) -> Result<Vec<Action>> {
        let (shape, pool_k) = self.shape()?;
        let w = match b.texture(self.w) {
            Some(t) => Weights::Texture(t),
            None => Weights::Buffer(b.get(self.w)),
        };
        let (x, bias, y) = (b.get(self.x), self.bias.map(|t| b.get(t)), b.get(self.out));
        match pool_k {
            None => matmul(gpu, shape, x, w, bias, y),
            Some(k) => matmul_maxpool(gpu, shape, k, x, w, bias, y),
        }
    }
    fn pack_const(&self, t: TensorId, data: &[f32]) -> Option<Vec<f32>> {
        (t == self.w).then(|| pack_weights(data, self.cin, self.cout))
    }
    fn const_texture(&self, gpu: &Gpu, t: TensorId) -> bool {
        t == self.w && self.texture_kernel(gpu)
    }
    fn reserve_scratch(&self, gpu: &Gpu) -> Result<()> {
        if self.texture_kernel(gpu) {
            gpu.scratch_texture(X_TEXTURE, (self.rows * self.cin / 4) as u64)?;
        }
        Ok(())
    }
    fn flops(&self) -> f64 {
        2.0 * (self.rows * self.cin * self.cout) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooled_tiles_are_powers_of_two_holding_whole_groups_or_even_chunks() {
        assert_eq!(pooled_tile(8, 32), (32, 4));
        assert_eq!(pooled_tile(16, 32), (32, 2));
        assert_eq!(pooled_tile(32, 32), (32, 1));
        assert_eq!(pooled_tile(64, 32), (32, 1));
        assert_eq!(pooled_tile(24, 32), (8, 1));
        assert_eq!(pooled_tile(24, 16), (8, 1));
        assert_eq!(pooled_tile(8, 16), (16, 2));
        for k in 1..=70 {
            for max_rows in [16, 32] {
                let (rows, per_tile) = pooled_tile(k, max_rows);
                assert!(rows.is_power_of_two() && rows <= max_rows && per_tile >= 1, "k = {k}: {rows} x {per_tile}");
                assert!(per_tile == 1 || rows == per_tile * k, "k = {k}: groups must fill the tile");
            }
        }
    }
}
