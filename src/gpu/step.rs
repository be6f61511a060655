//! A recorded kernel launch: pipeline + bind group + workgroup count, built
//! once and replayed into any compute pass.

use std::sync::Arc;

use wgpu::util::DeviceExt;

use super::Gpu;

pub struct Step {
    pub label: String,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    workgroups: [u32; 3],
    _params: Option<wgpu::Buffer>,
}

impl Step {
    /// Binds `buffers` to group 0, bindings 0..n in order, and `params` (a
    /// uniform block, if any) to binding n.
    pub fn new(
        gpu: &Gpu,
        label: impl Into<String>,
        pipeline: Arc<wgpu::ComputePipeline>,
        buffers: &[&wgpu::Buffer],
        params: Option<&[u8]>,
        workgroups: [u32; 3],
    ) -> Step {
        let label = label.into();
        let params = params.map(|p| {
            let mut bytes = p.to_vec();
            bytes.resize(bytes.len().max(16).next_multiple_of(16), 0);
            gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&label),
                contents: &bytes,
                usage: wgpu::BufferUsages::UNIFORM,
            })
        });
        let mut entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        if let Some(p) = &params {
            entries.push(wgpu::BindGroupEntry { binding: buffers.len() as u32, resource: p.as_entire_binding() });
        }
        let bind_group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        Step { label, pipeline, bind_group, workgroups, _params: params }
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        let [x, y, z] = self.workgroups;
        pass.dispatch_workgroups(x, y, z);
    }

    pub fn workgroups(&self) -> [u32; 3] {
        self.workgroups
    }
}

/// Workgroup counts for `n` items at `per_group` items per workgroup, folded
/// into 2-D when `n` exceeds the 65,535-per-dimension limit.
pub fn groups_1d(n: u32, per_group: u32) -> [u32; 3] {
    let g = n.div_ceil(per_group).max(1);
    if g <= 65535 {
        [g, 1, 1]
    } else {
        [65535, g.div_ceil(65535), 1]
    }
}
