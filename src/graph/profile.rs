//! Profiling of a planned graph for `halflow bench`, beside the executor
//! (which only runs): wall time per action submitted alone, or device time
//! per stage from timestamp queries.

use std::time::{Duration, Instant};

use super::gpu::GpuGraph;
use crate::gpu::{Action, Gpu};
use crate::Result;

/// Like [`GpuGraph::run`] but submits each action separately and returns
/// wall time per stage label (for `halflow bench`; adds submit overhead).
pub fn by_stage(exec: &GpuGraph, gpu: &Gpu, inputs: &[(&str, &[f32])]) -> Result<Vec<(String, Duration)>> {
    wall_times(exec, gpu, inputs, |i| exec.actions[i].0.clone())
}

/// Wall time per kernel kind (`matmul`, `knn`, ...), as [`by_stage`].
pub fn by_kernel(exec: &GpuGraph, gpu: &Gpu, inputs: &[(&str, &[f32])]) -> Result<Vec<(String, Duration)>> {
    wall_times(exec, gpu, inputs, |i| exec.actions[i].1.kind().to_string())
}

fn add_to(stages: &mut Vec<(String, Duration)>, label: &str, dt: Duration) {
    match stages.iter_mut().find(|(l, _)| l == label) {
        Some(s) => s.1 += dt,
        None => stages.push((label.to_string(), dt)),
    }
}

fn wall_times(
    exec: &GpuGraph,
    gpu: &Gpu,
    inputs: &[(&str, &[f32])],
    label_of: impl Fn(usize) -> String,
) -> Result<Vec<(String, Duration)>> {
    exec.write_inputs(gpu, inputs)?;
    let mut stages: Vec<(String, Duration)> = Vec::new();
    for i in 0..exec.actions.len() {
        let t = Instant::now();
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        exec.encode(&mut encoder, i..i + 1);
        gpu.wait(gpu.queue.submit([encoder.finish()]))?;
        add_to(&mut stages, &label_of(i), t.elapsed());
    }
    Ok(stages)
}

/// Device time per stage from timestamp queries: one compute pass per run
/// of consecutive kernels with the same stage label, timed at its
/// beginning and end, all in one submission (no per-kernel submit
/// overhead). `None` when the adapter has no timestamp queries.
pub fn by_stage_timestamps(exec: &GpuGraph, gpu: &Gpu, inputs: &[(&str, &[f32])]) -> Result<Option<Vec<(String, Duration)>>> {
    if !gpu.has_timestamps() {
        return Ok(None);
    }
    exec.write_inputs(gpu, inputs)?;
    // Runs of kernels with one label; copies (slices) go between passes.
    let mut runs: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, (label, action)) in exec.actions.iter().enumerate() {
        if let Action::Kernel(_) = action {
            match runs.last_mut() {
                Some((l, v)) if l == label && v.last() == Some(&(i - 1)) => v.push(i),
                _ => runs.push((label.clone(), vec![i])),
            }
        }
    }
    let count = (runs.len() * 2) as u32;
    let queries =
        gpu.device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("stages"), ty: wgpu::QueryType::Timestamp, count });
    let resolved = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("stage timestamps"),
        size: count as u64 * 8,
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    let mut next = 0usize;
    for (r, (_, members)) in runs.iter().enumerate() {
        // Copies that come before this run, in order.
        while next < members[0] {
            exec.encode(&mut encoder, next..next + 1);
            next += 1;
        }
        let writes = wgpu::ComputePassTimestampWrites {
            query_set: &queries,
            beginning_of_pass_write_index: Some(2 * r as u32),
            end_of_pass_write_index: Some(2 * r as u32 + 1),
        };
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: Some(writes) });
        for &i in members {
            if let Action::Kernel(step) = &exec.actions[i].1 {
                step.record(&mut pass);
            }
        }
        drop(pass);
        next = members.last().unwrap() + 1;
    }
    encoder.resolve_query_set(&queries, 0..count, &resolved, 0);
    gpu.wait(gpu.queue.submit([encoder.finish()]))?;
    let mut raw = vec![0u8; count as usize * 8];
    gpu.read_many(&mut [(&resolved, &mut raw[..])])?;
    let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&raw);
    let period = gpu.queue.get_timestamp_period() as f64;
    let mut stages: Vec<(String, Duration)> = Vec::new();
    for (r, (label, _)) in runs.iter().enumerate() {
        let dt = Duration::from_nanos((ticks[2 * r + 1].saturating_sub(ticks[2 * r]) as f64 * period) as u64);
        add_to(&mut stages, label, dt);
    }
    Ok(Some(stages))
}
