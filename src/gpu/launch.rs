//! One launch builder for every kernel: the host side of a shader entry point
//! ([`ShaderEntry`]: bindings in order, params layout, workgroup size) and
//! the checks every launch needs, done once here instead of per launcher:
//! buffer lengths, 32-bit counts, binding limits, and an error scope around
//! buffer and bind-group creation so that wgpu's validation becomes an
//! [`Error`] instead of a panic.

use std::sync::Arc;

use wgpu::util::DeviceExt;
use wgpu::Buffer;

use super::{groups_1d, Gpu, Step};
use crate::{Error, Result};

/// How a shader accesses a binding: a storage buffer, or a flat texture
/// ([`super::FlatTexture`], `texture_2d<f32>`, read with `textureLoad`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    ReadWrite,
    /// `texture_2d<f32>`.
    Texture,
}

/// One binding, named as the shader's global variable.
#[derive(Clone, Copy, Debug)]
pub struct Binding {
    /// The WGSL variable's name (error messages).
    pub name: &'static str,
    /// How the shader declares it.
    pub access: Access,
}

impl Binding {
    /// A read-only storage buffer.
    pub const fn read(name: &'static str) -> Binding {
        Binding { name, access: Access::Read }
    }
    /// A read-write storage buffer.
    pub const fn write(name: &'static str) -> Binding {
        Binding { name, access: Access::ReadWrite }
    }
    /// A flat texture.
    pub const fn texture(name: &'static str) -> Binding {
        Binding { name, access: Access::Texture }
    }
}

/// What a launch binds to one binding.
enum Resource<'a> {
    Buffer(&'a Buffer),
    Texture(&'a super::FlatTexture),
}

/// One member of a params (uniform) struct: name, byte offset, byte size.
pub type Field = (&'static str, usize, usize);

/// The host's view of one shader entry point: storage buffer and texture
/// bindings 0..n in order, then (when `params` is not empty) the uniform params block at
/// binding n. `tests/shaders.rs` checks every entry against the WGSL with naga.
#[derive(Debug)]
pub struct ShaderEntry {
    /// File stem in `shaders/` (also the pipeline-cache key).
    pub shader: &'static str,
    /// The WGSL source.
    pub source: &'static str,
    /// The entry point's name.
    pub entry: &'static str,
    /// Bindings 0..n in order.
    pub bindings: &'static [Binding],
    /// The params struct's members (empty: no params binding).
    pub params: &'static [Field],
    /// Invocations per workgroup when the shader takes it as the override
    /// constant `WG`; `None` where the shader fixes it (`fps`, `knn`).
    pub workgroup: Option<u32>,
    /// Compile without naga's runtime checks: set only where the shader
    /// clamps every index to the shape the launcher checked and bounds every
    /// loop by it (the shader's header comment says how).
    pub trusted: bool,
}

impl ShaderEntry {
    /// Storage buffers this entry binds.
    pub const fn storage_buffers(&self) -> u32 {
        let (mut n, mut i) = (0, 0);
        while i < self.bindings.len() {
            if !matches!(self.bindings[i].access, Access::Texture) {
                n += 1;
            }
            i += 1;
        }
        n
    }
}

/// Declares a `#[repr(C)]` params struct (all `u32`) with its layout as
/// `LAYOUT`, the host half of the WGSL struct of the same name and members.
#[macro_export]
macro_rules! params_struct {
    ($name:ident { $($field:ident),* $(,)? }) => {
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
        struct $name { $($field: u32),* }
        impl $name {
            #[allow(dead_code)]
            const LAYOUT: &'static [$crate::gpu::Field] =
                &[$((stringify!($field), std::mem::offset_of!($name, $field), 4)),*];
        }
    };
}

/// Product of sizes in u64, or an error naming `what` when it overflows.
pub fn elements(what: &str, dims: &[u64]) -> Result<u64> {
    dims.iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| Error::invalid(format!("{what}: shape {dims:?} overflows")))
}

/// A launch under construction; the first failed check is kept and returned by `build`.
pub struct Launch<'a> {
    gpu: &'a Gpu,
    entry: &'static ShaderEntry,
    label: &'static str,
    resources: Vec<Resource<'a>>,
    constants: Vec<(&'static str, f64)>,
    params: Vec<u8>,
    /// A generated source replacing the entry's (see [`Launch::generated`]).
    source: Option<String>,
    error: Option<Error>,
}

impl<'a> Launch<'a> {
    /// Starts a launch of `entry`; `label` names it in errors and profiles.
    pub fn new(gpu: &'a Gpu, entry: &'static ShaderEntry, label: &'static str) -> Self {
        Launch { gpu, entry, label, resources: Vec::new(), constants: Vec::new(), params: Vec::new(), source: None, error: None }
    }

    fn fail(&mut self, e: Error) {
        self.error.get_or_insert(e);
    }

    /// The next binding's name, and whether the shader declares it as a texture.
    fn next_binding(&self) -> (&'static str, bool) {
        self.entry.bindings.get(self.resources.len()).map_or(("?", false), |b| (b.name, b.access == Access::Texture))
    }

    /// Binds the next binding to `buffer`, which must hold `elems` 4-byte elements.
    pub fn bind(mut self, buffer: &'a Buffer, elems: u64) -> Self {
        let (name, texture) = self.next_binding();
        if texture {
            self.fail(Error::invalid(format!("{} {name}: a buffer bound to a texture binding", self.label)));
        }
        let need = elems.checked_mul(4);
        match need {
            Some(bytes) if buffer.size() >= bytes => {}
            _ => self.fail(Error::invalid(format!(
                "{} {name}: buffer of {} bytes, need {} ({elems} elements)",
                self.label,
                buffer.size(),
                need.map_or("more than 2^64".to_string(), |b| b.to_string()),
            ))),
        }
        self.resources.push(Resource::Buffer(buffer));
        self
    }

    /// Binds the next binding (a texture) to `texture`, which must hold `texels` texels.
    pub fn bind_texture(mut self, texture: &'a super::FlatTexture, texels: u64) -> Self {
        let (name, is_texture) = self.next_binding();
        if !is_texture || texture.texels < texels {
            self.fail(Error::invalid(format!(
                "{} {name}: texture of {} texels bound, need a texture binding of {texels}",
                self.label, texture.texels
            )));
        }
        self.resources.push(Resource::Texture(texture));
        self
    }

    /// Binds a stand-in for a binding the shader never reads in this configuration.
    pub fn unused(self, stand_in: &'a Buffer) -> Self {
        self.bind(stand_in, 0)
    }

    /// Sets the pipeline override constant `name`.
    pub fn constant(mut self, name: &'static str, value: f64) -> Self {
        self.constants.push((name, value));
        self
    }

    /// Compiles `source` (the entry's shader as the launcher generated it:
    /// same entry point and bindings) instead of the entry's own.
    pub fn generated(mut self, source: String) -> Self {
        self.source = Some(source);
        self
    }

    /// The params block's bytes (a [`params_struct!`](crate::params_struct) value).
    pub fn params<P: bytemuck::Pod>(mut self, params: &P) -> Self {
        self.params = bytemuck::bytes_of(params).to_vec();
        self
    }

    /// Finishes with enough workgroups of the entry's size for `invocations` (2-D fold past 65,535).
    pub fn invocations(self, invocations: u64) -> Result<Step> {
        let per_group = self.entry.workgroup.unwrap_or(1);
        match u32::try_from(invocations) {
            Ok(n) => self.workgroups(groups_1d(n, per_group)),
            Err(_) => {
                Err(Error::invalid(format!("{}: {invocations} invocations exceed the kernel's 32-bit indexing", self.label)))
            }
        }
    }

    /// Finishes with an explicit workgroup count.
    pub fn workgroups(mut self, workgroups: [u32; 3]) -> Result<Step> {
        let gpu = self.gpu;
        let limits = &gpu.limits;
        if self.resources.len() != self.entry.bindings.len() {
            self.fail(Error::invalid(format!(
                "{}: {} resources bound, the shader has {} bindings",
                self.label,
                self.resources.len(),
                self.entry.bindings.len()
            )));
        }
        if self.entry.storage_buffers() > limits.max_storage_buffers_per_shader_stage {
            self.fail(Error::Gpu(format!(
                "{}: binds {} storage buffers, the device allows {}",
                self.label,
                self.entry.storage_buffers(),
                limits.max_storage_buffers_per_shader_stage
            )));
        }
        let oversized = self.resources.iter().zip(self.entry.bindings).find_map(|(r, binding)| match r {
            Resource::Buffer(b) if b.size() > limits.max_storage_buffer_binding_size => Some((b, binding)),
            _ => None,
        });
        if let Some((b, binding)) = oversized {
            let e = Error::Gpu(format!(
                "{} {}: a {}-byte binding exceeds the device's {}-byte storage binding limit",
                self.label,
                binding.name,
                b.size(),
                limits.max_storage_buffer_binding_size
            ));
            self.fail(e);
        }
        if workgroups.iter().any(|&g| g > limits.max_compute_workgroups_per_dimension) {
            self.fail(Error::Gpu(format!("{}: {workgroups:?} workgroups exceed the device's limit", self.label)));
        }
        if let Some(e) = self.error {
            return Err(e);
        }
        let mut constants = self.constants;
        if let Some(wg) = self.entry.workgroup {
            constants.push(("WG", wg as f64));
        }
        let e = self.entry;
        let pipeline: Arc<wgpu::ComputePipeline> = match self.source {
            Some(source) => gpu.pipeline_generated(e.shader, &source, e.trusted, e.entry, &constants)?,
            None => gpu.pipeline(e.shader, e.source, e.trusted, e.entry, &constants)?,
        };
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let params = (!e.params.is_empty()).then(|| {
            let mut bytes = self.params;
            bytes.resize(bytes.len().max(16).next_multiple_of(16), 0);
            gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(self.label),
                contents: &bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            })
        });
        let mut entries: Vec<wgpu::BindGroupEntry> = self
            .resources
            .iter()
            .enumerate()
            .map(|(i, r)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: match r {
                    Resource::Buffer(b) => b.as_entire_binding(),
                    Resource::Texture(t) => wgpu::BindingResource::TextureView(&t.view),
                },
            })
            .collect();
        if let Some(p) = &params {
            entries.push(wgpu::BindGroupEntry { binding: self.resources.len() as u32, resource: p.as_entire_binding() });
        }
        let bind_group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("{}: {}", self.label, super::one_line(&err.to_string()))));
        }
        Ok(Step::from_parts(self.label.to_string(), pipeline, bind_group, workgroups, params))
    }
}
