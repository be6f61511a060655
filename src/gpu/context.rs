//! Instance, adapter and device; the pipeline cache; uploads and readback.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use wgpu::util::DeviceExt;

use super::pool::BufferPool;
use crate::{Error, Result};

/// WebGPU's default `maxStorageBuffersPerShaderStage`: an adapter that
/// offers it must be accepted (the kernels need at most
/// [`crate::kernels::STORAGE_BUFFERS`]).
pub const WEBGPU_STORAGE_BUFFERS: u32 = 8;
/// Largest single binding the kernels need (kitti preset, 16384 x 64 neighbours x 32 channels x 4 bytes
/// is 128 MiB; larger layers are split by the planner).
const REQUIRED_STORAGE_BINDING: u64 = 128 << 20;

const INSTALL_HINT: &str = "no GPU adapter found; on Debian/Ubuntu install the CPU Vulkan driver: \
apt-get install libvulkan1 mesa-vulkan-drivers (see README: Adapters)";

/// How to pick the adapter.
#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Case-insensitive substring of the adapter name; `None` reads `HALFLOW_ADAPTER`,
    /// and if that is unset prefers discrete > integrated > virtual > CPU.
    pub adapter: Option<String>,
    /// How long one submission may run before it counts as hung.
    pub timeout: Duration,
    /// Storage buffers one shader stage must be able to bind: the widest
    /// kernel's count, which the kernels (not this runtime) know.
    pub storage_buffers: u32,
    /// Request at most this many bytes per storage binding (tests of the
    /// binding limit; `None`: what the adapter offers, up to 1 GiB).
    pub max_storage_binding: Option<u64>,
    /// Use subgroup kernels where the adapter offers subgroups of the size
    /// they are written for (`false`: the portable kernels everywhere; the
    /// environment variable `HALFLOW_NO_SUBGROUPS=1` also turns them off).
    pub subgroups: bool,
    /// Let kernels written for it read operands from flat textures
    /// ([`super::FlatTexture`]; the lavapipe matmul), `false`: storage
    /// buffers only (also `HALFLOW_NO_TEXTURES=1`).
    pub textures: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        Self {
            adapter: None,
            timeout: Duration::from_secs(120),
            storage_buffers: crate::kernels::STORAGE_BUFFERS,
            max_storage_binding: None,
            subgroups: std::env::var_os("HALFLOW_NO_SUBGROUPS").is_none_or(|v| v.is_empty() || v == "0"),
            textures: std::env::var_os("HALFLOW_NO_TEXTURES").is_none_or(|v| v.is_empty() || v == "0"),
        }
    }
}

/// One adapter as `halflow info` shows it.
#[derive(Clone, Debug)]
pub struct AdapterSummary {
    /// The adapter's name (what `--adapter` / `HALFLOW_ADAPTER` match).
    pub name: String,
    /// Vulkan, Metal, DX12, GL.
    pub backend: String,
    /// Discrete, integrated, CPU, ...
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
}

impl AdapterSummary {
    fn of(info: &wgpu::AdapterInfo) -> Self {
        Self {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
        }
    }
}

fn instance() -> wgpu::Instance {
    // Vulkan only: the GL backend would offer a second "llvmpipe" adapter, and
    // Metal/DX12 are not compiled in (see Cargo.toml features).
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle().with_env();
    if desc.backends.is_empty() || desc.backends == wgpu::Backends::all() {
        desc.backends = wgpu::Backends::VULKAN;
    }
    wgpu::Instance::new(desc)
}

fn type_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Every adapter the instance offers, in preference order.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let mut adapters = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::all()));
    adapters.sort_by_key(|a| type_rank(a.get_info().device_type));
    adapters.iter().map(|a| AdapterSummary::of(&a.get_info())).collect()
}

/// A cache that builds each key's value once, even when several threads ask
/// for it at the same time (the others wait for the first): launches are
/// recorded on several threads, and compiling a pipeline twice costs as
/// much as the second thread saves. A failure is kept, as the value would be.
struct OnceMap<K, V> {
    cells: Mutex<HashMap<K, Arc<OnceCell<V>>>>,
}

/// One key's value, or the message of its failure.
type OnceCell<V> = OnceLock<std::result::Result<Arc<V>, String>>;

impl<K, V> Default for OnceMap<K, V> {
    fn default() -> Self {
        OnceMap { cells: Mutex::new(HashMap::new()) }
    }
}

impl<K: std::hash::Hash + Eq, V> OnceMap<K, V> {
    fn get_or_build(&self, key: K, build: impl FnOnce() -> Result<V>) -> Result<Arc<V>> {
        let cell = self.cells.lock().unwrap().entry(key).or_default().clone();
        let message = |e: Error| match e {
            Error::Gpu(m) => m,
            other => other.to_string(),
        };
        cell.get_or_init(|| build().map(Arc::new).map_err(message)).clone().map_err(Error::Gpu)
    }
}

/// A device and queue with the caches every kernel launch uses.
pub struct Gpu {
    /// The logical device.
    pub device: wgpu::Device,
    /// Its submission queue.
    pub queue: wgpu::Queue,
    /// The adapter the device was opened on.
    pub info: wgpu::AdapterInfo,
    /// The limits the device was opened with (the adapter's own).
    pub limits: wgpu::Limits,
    /// The optional features enabled (timestamps, subgroups where offered).
    pub features: wgpu::Features,
    /// Invocations per subgroup when the device has subgroup operations
    /// enabled and a fixed subgroup size; `None` otherwise.
    pub subgroup_size: Option<u32>,
    /// Whether kernels may read operands from flat textures ([`GpuOptions::textures`]).
    pub textures: bool,
    /// The device's shared buffer pool (graph intermediates).
    pub pool: BufferPool,
    timeout: Duration,
    pipelines: OnceMap<String, wgpu::ComputePipeline>,
    modules: OnceMap<(&'static str, String), wgpu::ShaderModule>,
    staging: Mutex<Option<wgpu::Buffer>>,
    scratch: Mutex<HashMap<&'static str, wgpu::Buffer>>,
    pub(super) scratch_textures: Mutex<HashMap<&'static str, super::FlatTexture>>,
    /// First uncaptured validation error or device loss, reported by the next wait.
    fault: Arc<Mutex<Option<String>>>,
}

impl Gpu {
    /// Opens the adapter `opts` picks (see [`GpuOptions::adapter`]).
    pub fn new(opts: &GpuOptions) -> Result<Gpu> {
        let instance = instance();
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        if adapters.is_empty() {
            return Err(Error::Gpu(INSTALL_HINT.into()));
        }
        adapters.sort_by_key(|a| type_rank(a.get_info().device_type));
        let wanted = opts.adapter.clone().or_else(|| std::env::var("HALFLOW_ADAPTER").ok()).filter(|s| !s.is_empty());
        let adapter = match &wanted {
            Some(sub) => {
                let lower = sub.to_lowercase();
                let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
                let pos = names
                    .iter()
                    .position(|n| n.to_lowercase().contains(&lower))
                    .ok_or_else(|| Error::Gpu(format!("no adapter name contains {sub:?}; available: {}", names.join(", "))))?;
                adapters.swap_remove(pos)
            }
            None => adapters.remove(0),
        };
        let info = adapter.get_info();
        let alimits = adapter.limits();
        if alimits.max_storage_buffers_per_shader_stage < opts.storage_buffers {
            return Err(Error::Gpu(format!(
                "adapter {} offers {} storage buffers per shader stage, the kernels need {}",
                info.name, alimits.max_storage_buffers_per_shader_stage, opts.storage_buffers
            )));
        }
        if alimits.max_compute_invocations_per_workgroup < 256 || alimits.max_compute_workgroup_storage_size < 16384 {
            return Err(Error::Gpu(format!("adapter {} has too small compute limits", info.name)));
        }
        let mut limits = wgpu::Limits::downlevel_defaults();
        limits.max_storage_buffers_per_shader_stage = opts.storage_buffers.max(limits.max_storage_buffers_per_shader_stage);
        limits.max_storage_buffer_binding_size = alimits.max_storage_buffer_binding_size.min(1 << 30);
        if limits.max_storage_buffer_binding_size < REQUIRED_STORAGE_BINDING {
            return Err(Error::Gpu(format!(
                "adapter {} allows {} MiB per storage binding, the kernels need {} MiB",
                info.name,
                limits.max_storage_buffer_binding_size >> 20,
                REQUIRED_STORAGE_BINDING >> 20
            )));
        }
        if let Some(cap) = opts.max_storage_binding {
            limits.max_storage_buffer_binding_size = limits.max_storage_buffer_binding_size.min(cap.max(4));
        }
        limits.max_buffer_size = alimits.max_buffer_size.min(1 << 31);
        limits.max_compute_workgroup_storage_size = alimits.max_compute_workgroup_storage_size.min(32768);
        limits.max_compute_invocations_per_workgroup = 256;
        limits.max_compute_workgroup_size_x = 256;
        limits.max_compute_workgroup_size_y = 256;
        limits.max_compute_workgroups_per_dimension = alimits.max_compute_workgroups_per_dimension;
        // Flat textures (matmul operands on lavapipe) are TEXELS_PER_ROW wide and as tall as this allows.
        limits.max_texture_dimension_2d = alimits.max_texture_dimension_2d;
        let mut wanted_features = wgpu::Features::TIMESTAMP_QUERY;
        if opts.subgroups {
            wanted_features |= wgpu::Features::SUBGROUP;
        }
        let features = adapter.features() & wanted_features;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("halflow"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu(format!("{}: cannot create device: {}", info.name, super::one_line(&e.to_string()))))?;
        // Errors outside an error scope and device loss are recorded, not
        // panicked on (wgpu's default), and fail the next wait.
        let fault: Arc<Mutex<Option<String>>> = Arc::default();
        let sink = fault.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            sink.lock().unwrap().get_or_insert_with(|| super::one_line(&e.to_string()));
        }));
        let sink = fault.clone();
        device.set_device_lost_callback(move |reason, msg| {
            sink.lock().unwrap().get_or_insert_with(|| format!("device lost ({reason:?}): {}", super::one_line(&msg)));
        });
        let subgroup_size = (features.contains(wgpu::Features::SUBGROUP) && info.subgroup_min_size == info.subgroup_max_size)
            .then_some(info.subgroup_min_size);
        Ok(Gpu {
            textures: opts.textures,
            fault,
            pool: BufferPool::new(device.clone()),
            device,
            queue,
            info,
            limits,
            subgroup_size,
            features,
            timeout: opts.timeout,
            pipelines: OnceMap::default(),
            modules: OnceMap::default(),
            staging: Mutex::new(None),
            scratch: Mutex::new(HashMap::new()),
            scratch_textures: Mutex::new(HashMap::new()),
        })
    }

    /// Adapter name, backend and type in one line.
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.backend, self.info.device_type)
    }

    /// The compute pipeline for `entry` of a shader, specialised by override
    /// `constants`; compiled once per (shader, entry, constants) and cached.
    pub fn pipeline(
        &self,
        shader: &'static str,
        source: &'static str,
        trusted: bool,
        entry: &str,
        constants: &[(&str, f64)],
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        self.pipeline_of(shader, "", source, trusted, entry, constants)
    }

    /// [`pipeline`](Self::pipeline) for a source the launcher generated
    /// (e.g. with constants written into the code): cached per source text.
    pub fn pipeline_generated(
        &self,
        shader: &'static str,
        source: &str,
        trusted: bool,
        entry: &str,
        constants: &[(&str, f64)],
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        self.pipeline_of(shader, source, source, trusted, entry, constants)
    }

    /// Cached by shader name, `variant` (a generated source's text, else
    /// empty), entry and constants.
    fn pipeline_of(
        &self,
        shader: &'static str,
        variant: &str,
        source: &str,
        trusted: bool,
        entry: &str,
        constants: &[(&str, f64)],
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        let label = format!("{shader}:{entry}:{constants:?}");
        let key = format!("{label}\n{variant}");
        self.pipelines.get_or_build(key, || {
            let module = self.module(shader, variant, source, trusted)?;
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
                cache: None,
            });
            match pollster::block_on(scope.pop()) {
                Some(err) => Err(Error::Gpu(format!("pipeline {label}: {err}"))),
                None => Ok(pipeline),
            }
        })
    }

    /// The shader module of `shader` (and `variant`, see [`Self::pipeline_of`]);
    /// `trusted` modules are compiled without
    /// naga's runtime checks (index clamping, loop bounding), for shaders
    /// whose launcher proves every index in range and every loop bounded.
    fn module(&self, shader: &'static str, variant: &str, source: &str, trusted: bool) -> Result<Arc<wgpu::ShaderModule>> {
        self.modules.get_or_build((shader, variant.to_string()), || {
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let desc = wgpu::ShaderModuleDescriptor { label: Some(shader), source: wgpu::ShaderSource::Wgsl(source.into()) };
            let module = if trusted {
                // SAFETY: the launchers of trusted shaders check every buffer's
                // length against the shape (`Launch::bind`) and the shaders clamp
                // every index to those shapes; their loops are bounded by shape
                // parameters (see the shader's header comment).
                unsafe { self.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
            } else {
                self.device.create_shader_module(desc)
            };
            match pollster::block_on(scope.pop()) {
                Some(err) => Err(Error::Gpu(format!("shader {shader}: {err}"))),
                None => Ok(module),
            }
        })
    }

    /// A storage buffer initialised with `data` (not pooled: weights, inputs in tests).
    pub fn upload<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        // wgpu rejects zero-sized bindings; keep one element of padding.
        let contents: &[u8] = if bytes.is_empty() { &[0u8; 4] } else { bytes };
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        })
    }

    /// A zeroed storage buffer of `bytes` bytes (not pooled).
    pub fn storage(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Refuses a buffer the device cannot hold, naming it (instead of a wgpu validation error).
    pub fn check_buffer_size(&self, label: &str, bytes: u64) -> Result<()> {
        if bytes > self.limits.max_buffer_size {
            return Err(Error::Gpu(format!(
                "{label}: a {bytes}-byte buffer exceeds the device's {}-byte buffer limit",
                self.limits.max_buffer_size
            )));
        }
        Ok(())
    }

    /// [`upload`](Self::upload) with the size checked first.
    pub fn try_upload<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> Result<wgpu::Buffer> {
        self.check_buffer_size(label, std::mem::size_of_val(data) as u64)?;
        Ok(self.upload(label, data))
    }

    /// [`storage`](Self::storage) with the size checked first.
    pub fn try_storage(&self, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
        self.check_buffer_size(label, bytes)?;
        Ok(self.storage(label, bytes))
    }

    /// A device-wide working buffer named `label` of at least `bytes` bytes, for
    /// kernels whose launches need temporary storage between their own steps
    /// (knn's grid): every launch with the same label shares one buffer, which
    /// grows when a launch needs more (steps recorded earlier keep the smaller
    /// one alive). Sharing is safe because launches on a device run in order.
    pub fn scratch(&self, label: &'static str, bytes: u64) -> Result<wgpu::Buffer> {
        let mut map = self.scratch.lock().unwrap();
        if let Some(b) = map.get(label).filter(|b| b.size() >= bytes) {
            return Ok(b.clone());
        }
        let buffer = self.try_storage(label, bytes)?;
        map.insert(label, buffer.clone());
        Ok(buffer)
    }

    /// Whether a shader may run past 65,535 loop iterations: Mesa's llvmpipe
    /// before 25 silently stops it there (kernels with longer loops have a
    /// bounded fallback).
    pub fn long_loops(&self) -> bool {
        mesa_major(&self.info.driver_info).is_none_or(|major| major >= 25)
    }

    /// Bytes of all current scratch buffers and textures (see [`scratch`](Self::scratch)).
    pub fn scratch_bytes(&self) -> u64 {
        let textures: u64 = self.scratch_textures.lock().unwrap().values().map(|t| t.texels * 16).sum();
        self.scratch.lock().unwrap().values().map(|b| b.size()).sum::<u64>() + textures
    }

    /// Overwrite the start of a buffer with `data`.
    pub fn write<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, data: &[T]) {
        if !data.is_empty() {
            self.queue.write_buffer(buffer, 0, bytemuck::cast_slice(data));
        }
    }

    /// Record `actions` in order (kernels and copies), submit and wait.
    pub fn run_actions(&self, actions: &[super::Action]) -> Result<()> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        super::encode(&mut encoder, &actions.iter().collect::<Vec<_>>());
        let index = self.queue.submit([encoder.finish()]);
        self.wait(index)
    }

    /// Record `steps` into one compute pass, submit and wait.
    pub fn run(&self, steps: &[&super::Step]) -> Result<()> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            for s in steps {
                s.record(&mut pass);
            }
        }
        let index = self.queue.submit([encoder.finish()]);
        self.wait(index)
    }

    /// Wait for a submission, failing after the configured timeout instead of
    /// hanging, or with the first recorded device fault.
    pub fn wait(&self, index: wgpu::SubmissionIndex) -> Result<()> {
        let polled = self
            .device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: Some(self.timeout) })
            .map(|_| ())
            .map_err(|e| {
                Error::Gpu(format!("waiting for the device ({:?} timeout): {}", self.timeout, super::one_line(&e.to_string())))
            });
        self.check_fault()?;
        polled
    }

    /// The first uncaptured device error or device loss since the device was made, if any.
    pub fn check_fault(&self) -> Result<()> {
        match self.fault.lock().unwrap().as_ref() {
            Some(msg) => Err(Error::Gpu(msg.clone())),
            None => Ok(()),
        }
    }

    /// Copy the first `count` elements of `buffer` back to the host (one reused staging buffer).
    pub fn read<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, count: usize) -> Result<Vec<T>> {
        let mut out = vec![T::zeroed(); count];
        self.read_many(&mut [(buffer, bytemuck::cast_slice_mut(&mut out))])?;
        Ok(out)
    }

    /// Copy several buffers' starts into host slices with one submit and one map.
    pub fn read_many(&self, targets: &mut [(&wgpu::Buffer, &mut [u8])]) -> Result<()> {
        let total: u64 = targets.iter().map(|(_, d)| (d.len() as u64).next_multiple_of(256)).sum();
        if total == 0 {
            return Ok(());
        }
        let mut guard = self.staging.lock().unwrap();
        if guard.as_ref().is_none_or(|b| b.size() < total) {
            *guard = Some(self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("staging"),
                size: total.next_power_of_two(),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let staging = guard.as_ref().unwrap();
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let mut offset = 0u64;
        for (buf, dst) in targets.iter() {
            let len = (dst.len() as u64).next_multiple_of(4);
            if len > buf.size() {
                return Err(Error::invalid(format!("read of {} bytes from a {}-byte buffer", dst.len(), buf.size())));
            }
            encoder.copy_buffer_to_buffer(buf, 0, staging, offset, len);
            offset += len.next_multiple_of(256);
        }
        let index = self.queue.submit([encoder.finish()]);
        let slice = staging.slice(..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait(index)?;
        rx.recv_timeout(self.timeout)
            .map_err(|_| Error::Gpu("readback never completed".into()))?
            .map_err(|e| Error::Gpu(format!("readback failed: {e}")))?;
        {
            let view = slice.get_mapped_range().map_err(|e| Error::Gpu(format!("readback map: {e}")))?;
            let mut offset = 0usize;
            for (_, dst) in targets.iter_mut() {
                dst.copy_from_slice(&view[offset..offset + dst.len()]);
                offset += (dst.len() as u64).next_multiple_of(256) as usize;
            }
        }
        staging.unmap();
        Ok(())
    }

    /// Whether GPU timestamp queries are enabled (per-kernel profiles).
    pub fn has_timestamps(&self) -> bool {
        self.features.contains(wgpu::Features::TIMESTAMP_QUERY)
    }
}

/// The major version in a driver string such as "Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)".
fn mesa_major(driver_info: &str) -> Option<u32> {
    let rest = &driver_info[driver_info.find("Mesa ")? + 5..];
    rest.split('.').next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::mesa_major;

    #[test]
    fn mesa_versions_are_read_from_the_driver_string() {
        assert_eq!(mesa_major("Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)"), Some(25));
        assert_eq!(mesa_major("Mesa 22.3.6 (LLVM 15.0.6)"), Some(22));
        assert_eq!(mesa_major("560.35.03"), None);
    }
}
