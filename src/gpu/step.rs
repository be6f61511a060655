//! A recorded kernel launch: pipeline + bind group + workgroup count, built
//! once (by [`super::Launch`]) and replayed into any compute pass; and the
//! other recorded actions, copies (buffer to buffer, buffer to flat texture).

use std::sync::Arc;

/// One kernel launch, ready to record (any number of times).
pub struct Step {
    /// The launch's label (profiles, errors).
    pub label: String,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    workgroups: [u32; 3],
    _params: Option<wgpu::Buffer>,
}

impl Step {
    pub(crate) fn from_parts(
        label: String,
        pipeline: Arc<wgpu::ComputePipeline>,
        bind_group: wgpu::BindGroup,
        workgroups: [u32; 3],
        params: Option<wgpu::Buffer>,
    ) -> Step {
        Step { label, pipeline, bind_group, workgroups, _params: params }
    }

    /// Records the dispatch into `pass`.
    pub fn record(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        let [x, y, z] = self.workgroups;
        pass.dispatch_workgroups(x, y, z);
    }

    /// The dispatch size (x, y, z workgroups).
    pub fn workgroups(&self) -> [u32; 3] {
        self.workgroups
    }
}

/// One recorded action of a graph run: a kernel launch or a copy.
pub enum Action {
    /// A kernel launch.
    Kernel(Step),
    /// A buffer-to-buffer copy (offsets and length in bytes).
    Copy {
        /// Source buffer.
        src: wgpu::Buffer,
        /// Byte offset in `src`.
        src_offset: u64,
        /// Destination buffer.
        dst: wgpu::Buffer,
        /// Byte offset in `dst`.
        dst_offset: u64,
        /// Bytes copied.
        bytes: u64,
    },
    /// The first `texels` texels (4 f32 each) of `src` into a flat texture.
    ToTexture {
        /// Source buffer.
        src: wgpu::Buffer,
        /// Destination texture.
        dst: super::FlatTexture,
        /// Texels copied.
        texels: u64,
    },
}

impl Action {
    /// `kernel` label of a launch, `copy` for a copy.
    pub fn kind(&self) -> &str {
        match self {
            Action::Kernel(s) => &s.label,
            Action::Copy { .. } => "copy",
            Action::ToTexture { .. } => "copy_to_texture",
        }
    }
}

/// Records `actions` in order: consecutive kernels share one compute pass.
pub fn encode(encoder: &mut wgpu::CommandEncoder, actions: &[&Action]) {
    let mut i = 0;
    while i < actions.len() {
        match actions[i] {
            Action::Copy { src, src_offset, dst, dst_offset, bytes } => {
                encoder.copy_buffer_to_buffer(src, *src_offset, dst, *dst_offset, *bytes);
                i += 1;
            }
            Action::ToTexture { src, dst, texels } => {
                dst.copy_from(encoder, src, *texels);
                i += 1;
            }
            Action::Kernel(_) => {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                while let Some(Action::Kernel(step)) = actions.get(i) {
                    step.record(&mut pass);
                    i += 1;
                }
            }
        }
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
