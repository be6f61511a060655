//! GPU executor: plans a graph once (buffers from the pool, constants
//! uploaded, every kernel launch recorded as a [`Step`](crate::gpu::Step)),
//! then each run writes the inputs, replays all steps in one command buffer
//! and reads the requested outputs back in one copy.

use std::collections::HashMap;

use super::ir::{ConstData, DType, Graph, TensorId, TensorKind};
use super::plan::{plan, Plan};
use crate::gpu::{Action, FlatTexture, Gpu};
use crate::kernels::op::{DeviceTensors, Tensors};
use crate::{Error, Result};

impl Tensors<wgpu::Buffer> for GpuGraph {
    fn get(&self, t: TensorId) -> &wgpu::Buffer {
        self.buf(t)
    }
}

impl DeviceTensors for GpuGraph {
    fn texture(&self, t: TensorId) -> Option<&FlatTexture> {
        self.textures.get(&t)
    }
}

/// A host copy of one output.
#[derive(Clone, Debug)]
pub enum HostTensor {
    /// An f32 tensor's values.
    F32(Vec<f32>),
    /// A u32 tensor's values.
    U32(Vec<u32>),
}

impl HostTensor {
    /// The values of an f32 output; an error for a u32 one.
    pub fn f32(&self) -> Result<&[f32]> {
        match self {
            HostTensor::F32(v) => Ok(v),
            HostTensor::U32(_) => Err(Error::invalid("expected an f32 output")),
        }
    }
    /// The values of a u32 output; an error for an f32 one.
    pub fn u32(&self) -> Result<&[u32]> {
        match self {
            HostTensor::U32(v) => Ok(v),
            HostTensor::F32(_) => Err(Error::invalid("expected a u32 output")),
        }
    }
}

/// A [`Graph`] planned on one device: buffers allocated, constants uploaded,
/// launches recorded; [`GpuGraph::run`] replays it.
pub struct GpuGraph {
    graph: Graph,
    plan: Plan,
    /// Every buffer the graph uses: constants, inputs, slots.
    buffers: Vec<wgpu::Buffer>,
    /// Buffer index of each tensor (None for dead temps and textures).
    buffer_of: Vec<Option<usize>>,
    /// Constants every reader takes as a flat texture ([`crate::kernels::op::Op::const_texture`]).
    textures: HashMap<TensorId, FlatTexture>,
    /// `buffers[first_slot..]` came from the pool and go back to it on drop.
    first_slot: usize,
    pub(super) actions: Vec<(String, Action)>,
    const_bytes: u64,
    pool: crate::gpu::BufferPool,
}

impl Drop for GpuGraph {
    /// Gives the planner's slots back to the pool: the next graph planned on
    /// this device (another preset, a rebuilt engine) reuses them.
    fn drop(&mut self) {
        for buffer in self.buffers.drain(..).skip(self.first_slot) {
            self.pool.release(buffer);
        }
    }
}

impl GpuGraph {
    /// Checks and plans `graph` on `gpu` (see the module doc).
    pub fn new(gpu: &Gpu, graph: Graph) -> Result<GpuGraph> {
        graph.check()?;
        let plan = plan(&graph);
        let mut buffers = Vec::new();
        let mut buffer_of = vec![None; graph.tensors.len()];
        let mut const_bytes = 0;
        let mut readers: HashMap<TensorId, Vec<usize>> = HashMap::new();
        for &i in &plan.live_ops {
            for (t, _) in graph.ops[i].inputs() {
                readers.entry(t).or_default().push(i);
            }
        }
        let mut textures = HashMap::new();
        for (t, info) in graph.tensors.iter().enumerate() {
            match &info.kind {
                TensorKind::Const(data) if readers.contains_key(&t) => {
                    let data = device_layout(&graph, t, data);
                    let is_output = graph.outputs.iter().any(|(_, o)| *o == t);
                    let as_texture = !is_output && readers[&t].iter().all(|&i| graph.ops[i].const_texture(gpu, t));
                    if as_texture {
                        let texture = gpu.flat_texture_init(&info.name, bytemuck::cast_slice(&data))?;
                        const_bytes += texture.texels * 16;
                        textures.insert(t, texture);
                        continue;
                    }
                    const_bytes += data.len() as u64 * 4;
                    buffers.push(gpu.try_upload(&info.name, &data)?);
                    buffer_of[t] = Some(buffers.len() - 1);
                }
                TensorKind::Input => {
                    buffers.push(gpu.try_storage(&info.name, info.len as u64 * 4)?);
                    buffer_of[t] = Some(buffers.len() - 1);
                }
                _ => {}
            }
        }
        let first_slot = buffers.len();
        for &bytes in &plan.slot_bytes {
            gpu.check_buffer_size("intermediate", bytes)?;
            buffers.push(gpu.pool.acquire(bytes));
        }
        for (t, slot) in plan.slot_of.iter().enumerate() {
            if let Some(s) = slot {
                buffer_of[t] = Some(first_slot + s);
            }
        }
        let pool = gpu.pool.clone();
        let mut exec = GpuGraph { graph, plan, buffers, buffer_of, textures, first_slot, actions: Vec::new(), const_bytes, pool };
        exec.record(gpu)?;
        Ok(exec)
    }

    /// Bytes of intermediate buffers (beyond weights and inputs).
    pub fn temp_bytes(&self) -> u64 {
        self.plan.temp_bytes()
    }

    /// The planner's floor for intermediate bytes (peak of live tensors).
    pub fn peak_live_bytes(&self) -> u64 {
        self.plan.peak_live_bytes
    }

    /// Bytes of the input buffers.
    pub fn input_bytes(&self) -> u64 {
        self.graph.tensors.iter().filter(|t| t.kind == TensorKind::Input).map(|t| t.len as u64 * 4).sum()
    }

    /// Bytes of constants (weights) on the device, texture rows included.
    pub fn const_bytes(&self) -> u64 {
        self.const_bytes
    }

    /// The graph as built (before dead-node removal).
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    fn buf(&self, t: usize) -> &wgpu::Buffer {
        &self.buffers[self.buffer_of[t].expect("planned tensor has a buffer")]
    }

    /// Records every op's launches, on as many threads as there are cores:
    /// recording compiles the pipelines, one at a time per thread on
    /// lavapipe (most of a one-pair `halflow flow`). Actions keep op order.
    fn record(&mut self, gpu: &Gpu) -> Result<()> {
        let ops = &self.plan.live_ops;
        for &i in ops {
            self.graph.ops[i].reserve_scratch(gpu)?;
        }
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, ops.len().max(1));
        let this = &*self;
        let mut launched: Vec<(usize, Result<Vec<Action>>)> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|t| {
                    // Interleaved, so that every thread meets each kind of op early.
                    scope.spawn(move || {
                        (t..ops.len()).step_by(threads).map(|n| (n, this.graph.ops[ops[n]].launch(gpu, this))).collect::<Vec<_>>()
                    })
                })
                .collect();
            workers.into_iter().flat_map(|w| w.join().expect("a recording thread panicked")).collect()
        });
        launched.sort_by_key(|(n, _)| *n);
        let mut actions = Vec::new();
        for (n, result) in launched {
            let stage = &self.graph.stages[ops[n]];
            actions.extend(result?.into_iter().map(|a| (stage.clone(), a)));
        }
        self.actions = actions;
        Ok(())
    }

    /// Writes `inputs` (by name), runs every step, reads back `read` (by output name).
    pub fn run(&self, gpu: &Gpu, inputs: &[(&str, &[f32])], read: &[&str]) -> Result<HashMap<String, HostTensor>> {
        self.write_inputs(gpu, inputs)?;
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        self.encode(&mut encoder, 0..self.actions.len());
        let index = gpu.queue.submit([encoder.finish()]);
        gpu.wait(index)?;
        self.read_outputs(gpu, read)
    }

    pub(super) fn write_inputs(&self, gpu: &Gpu, inputs: &[(&str, &[f32])]) -> Result<()> {
        for (t, info) in self.graph.tensors.iter().enumerate() {
            if info.kind != TensorKind::Input {
                continue;
            }
            let data = inputs
                .iter()
                .find(|(n, _)| *n == info.name)
                .ok_or_else(|| Error::invalid(format!("graph input {} not given", info.name)))?
                .1;
            if data.len() != info.len {
                return Err(Error::invalid(format!("graph input {}: {} values, expected {}", info.name, data.len(), info.len)));
            }
            gpu.write(self.buf(t), data);
        }
        Ok(())
    }

    pub(super) fn encode(&self, encoder: &mut wgpu::CommandEncoder, range: std::ops::Range<usize>) {
        let actions: Vec<&Action> = self.actions[range].iter().map(|(_, a)| a).collect();
        crate::gpu::encode(encoder, &actions);
    }

    fn read_outputs(&self, gpu: &Gpu, read: &[&str]) -> Result<HashMap<String, HostTensor>> {
        let mut picked = Vec::new();
        for name in read {
            let t = self
                .graph
                .outputs
                .iter()
                .find(|(n, _)| n == name)
                .ok_or_else(|| Error::invalid(format!("graph has no output {name}")))?
                .1;
            picked.push((name.to_string(), t));
        }
        let mut host: Vec<Vec<u8>> = picked.iter().map(|(_, t)| vec![0u8; self.graph.tensors[*t].len * 4]).collect();
        let mut targets: Vec<(&wgpu::Buffer, &mut [u8])> =
            picked.iter().zip(host.iter_mut()).map(|((_, t), h)| (self.buf(*t), h.as_mut_slice())).collect();
        gpu.read_many(&mut targets)?;
        Ok(picked
            .into_iter()
            .zip(host)
            .map(|((name, t), bytes)| {
                let v = match self.graph.tensors[t].dtype {
                    DType::F32 => HostTensor::F32(bytemuck::pod_collect_to_vec(&bytes)),
                    DType::U32 => HostTensor::U32(bytemuck::pod_collect_to_vec(&bytes)),
                };
                (name, v)
            })
            .collect())
    }
}

/// Constant `t` as the kernels want it on the device: in the layout of the
/// op that reads it (packed matmul weights), else as it is.
fn device_layout(graph: &Graph, t: TensorId, data: &ConstData) -> Vec<u32> {
    match data {
        ConstData::F32(v) => {
            let packed = graph.ops.iter().find_map(|op| op.pack_const(t, v));
            bytemuck::cast_slice(packed.as_deref().unwrap_or(v)).to_vec()
        }
        ConstData::U32(v) => v.clone(),
    }
}
