//! Flat textures: an f32 array held in an `rgba32float` 2-D texture, four
//! consecutive values per texel, [`TEXELS_PER_ROW`] texels per texture row
//! (texel `t` at `(t % TEXELS_PER_ROW, t / TEXELS_PER_ROW)`, a mask and a
//! shift in WGSL). Why: lavapipe loads a storage buffer lane by lane with a
//! bounds check and a branch per value, but fetches a texel with one 16-byte
//! load per lane, so a kernel that reads the same values many times (matmul)
//! reads them from a texture filled by a copy (docs/performance.md).

use super::Gpu;
use crate::{Error, Result};

/// Texels per texture row: a power of two within wgpu's default 2-D limit
/// (2,048), and a whole number of the 256-byte copy rows wgpu requires.
pub const TEXELS_PER_ROW: u32 = 2048;

/// An f32 array of `4 * texels` values in an `rgba32float` texture (see the module doc).
#[derive(Clone, Debug)]
pub struct FlatTexture {
    /// The `rgba32float` texture, [`TEXELS_PER_ROW`] texels wide.
    pub texture: wgpu::Texture,
    /// Its view, as bound.
    pub view: wgpu::TextureView,
    /// Texels the texture holds (whole rows).
    pub texels: u64,
}

impl FlatTexture {
    /// Records the copy of the first `texels` texels (`4 * texels` f32 values)
    /// of `src` into this texture: the whole rows, then the partial last row.
    pub fn copy_from(&self, encoder: &mut wgpu::CommandEncoder, src: &wgpu::Buffer, texels: u64) {
        let per_row = TEXELS_PER_ROW as u64;
        let (full, rest) = (texels / per_row, texels % per_row);
        let bytes_per_row = TEXELS_PER_ROW * 16;
        let copy = |encoder: &mut wgpu::CommandEncoder, row: u64, width: u32, height: u32| {
            encoder.copy_buffer_to_texture(
                wgpu::TexelCopyBufferInfo {
                    buffer: src,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: row * bytes_per_row as u64,
                        bytes_per_row: Some(bytes_per_row),
                        rows_per_image: None,
                    },
                },
                wgpu::TexelCopyTextureInfo {
                    texture: &self.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: row as u32, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            );
        };
        if full > 0 {
            copy(encoder, 0, TEXELS_PER_ROW, full as u32);
        }
        if rest > 0 {
            copy(encoder, full, rest as u32, 1);
        }
    }
}

impl Gpu {
    /// Whether a flat texture of `texels` texels fits the device's 2-D limit.
    pub fn flat_texture_fits(&self, texels: u64) -> bool {
        texels.div_ceil(TEXELS_PER_ROW as u64) <= self.limits.max_texture_dimension_2d as u64
    }

    /// A new flat texture of at least `texels` texels (contents unspecified).
    pub fn flat_texture(&self, label: &str, texels: u64) -> Result<FlatTexture> {
        if !self.flat_texture_fits(texels) {
            return Err(Error::Gpu(format!(
                "{label}: {texels} texels exceed the device's {}-row texture limit",
                self.limits.max_texture_dimension_2d
            )));
        }
        let rows = texels.div_ceil(TEXELS_PER_ROW as u64).max(1) as u32;
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: TEXELS_PER_ROW, height: rows, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        Ok(FlatTexture { texture, view, texels: rows as u64 * TEXELS_PER_ROW as u64 })
    }

    /// A flat texture holding `data` (a whole number of texels: 4 values each),
    /// uploaded like a buffer's contents (constants a kernel reads as a texture).
    pub fn flat_texture_init(&self, label: &str, data: &[f32]) -> Result<FlatTexture> {
        if !data.len().is_multiple_of(4) {
            return Err(Error::invalid(format!("{label}: {} values are not whole texels of 4", data.len())));
        }
        let texels = data.len() as u64 / 4;
        let texture = self.flat_texture(label, texels)?;
        // Whole rows: the data padded with zeros to the texture's size.
        let mut rows = data.to_vec();
        rows.resize(texture.texels as usize * 4, 0.0);
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(&rows),
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(TEXELS_PER_ROW * 16), rows_per_image: None },
            texture.texture.size(),
        );
        Ok(texture)
    }

    /// A flat texture filled once with the first `texels` texels of `src`
    /// (constants read by one kernel, e.g. packed weights), copied by its
    /// own submission, which runs before any later one.
    pub fn flat_texture_of(&self, label: &str, src: &wgpu::Buffer, texels: u64) -> Result<FlatTexture> {
        let texture = self.flat_texture(label, texels)?;
        let mut encoder = self.device.create_command_encoder(&Default::default());
        texture.copy_from(&mut encoder, src, texels);
        self.queue.submit([encoder.finish()]);
        Ok(texture)
    }

    /// The device-wide flat texture named `label` with at least `texels`
    /// texels, shared like [`scratch`](Self::scratch) buffers: a kernel
    /// copies its input in just before it reads it.
    pub fn scratch_texture(&self, label: &'static str, texels: u64) -> Result<FlatTexture> {
        let mut map = self.scratch_textures.lock().unwrap();
        if let Some(t) = map.get(label).filter(|t| t.texels >= texels) {
            return Ok(t.clone());
        }
        let texture = self.flat_texture(label, texels)?;
        map.insert(label, texture.clone());
        Ok(texture)
    }
}
