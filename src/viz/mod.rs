//! Pictures (PNG) of clouds, flow and trajectories, rasterised by hand. No GPU.
//!
//! - [`bird_eye_flow`]: top view of PC1 (blue), PC2 (green) and PC1 + flow (red).
//! - [`trajectory_plot`]: top view of an estimated trajectory against ground truth.
//! - [`Image::save_png`]: atomic write (temp file in the same directory, then rename).

pub mod bird_eye;
pub mod font;
mod trajectory;

pub use bird_eye::{bird_eye_flow, BirdEyeOptions, FLOWED_COLOR, PC1_COLOR, PC2_COLOR};
pub use trajectory::{trajectory_plot, TrajectoryOptions, EST_COLOR, GT_COLOR};

use crate::Result;
use std::path::Path;

/// Background.
pub const WHITE: [u8; 3] = [255, 255, 255];
/// Text, scale bar.
pub const BLACK: [u8; 3] = [0, 0, 0];

/// An RGB8 picture, row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Columns (pixels).
    pub width: u32,
    /// Rows (pixels).
    pub height: u32,
    /// width · height · 3 bytes.
    pub data: Vec<u8>,
}

impl Image {
    /// A picture filled with `color`.
    pub fn new(width: u32, height: u32, color: [u8; 3]) -> Image {
        let data = color.iter().copied().cycle().take(width as usize * height as usize * 3).collect();
        Image { width, height, data }
    }

    /// The colour at column `x`, row `y` (panics outside the picture).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Blend `color` over pixel (x, y) with opacity `alpha` (1 = overwrite); outside: no-op.
    pub fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        for (px, c) in self.data[i..i + 3].iter_mut().zip(color) {
            let old = *px as f32;
            *px = (old + (c as f32 - old) * alpha).round() as u8;
        }
    }

    /// Paints the `w` × `h` rectangle with top-left corner (x, y), clipped to the picture.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: u32, h: u32, color: [u8; 3]) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.blend(xx, yy, color, 1.0);
            }
        }
    }

    /// A square dot of side 2r + 1 centred on (x, y).
    pub fn dot(&mut self, x: i64, y: i64, r: u32, color: [u8; 3], alpha: f32) {
        let r = r as i64;
        for yy in y - r..=y + r {
            for xx in x - r..=x + r {
                self.blend(xx, yy, color, alpha);
            }
        }
    }

    /// A line of dots (Bresenham-style by sampling), `r` as in [`Image::dot`].
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], r: u32, color: [u8; 3], alpha: f32) {
        let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as i64).clamp(1, 100_000);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
            self.dot(x.round() as i64, y.round() as i64, r, color, alpha);
        }
    }

    /// Write as PNG: to a temp file in the same directory, renamed onto `path` when complete.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        // Through io::atomic_write: temp file + rename, usual file permissions.
        crate::io::atomic_write(path, |w| {
            let mut enc = png::Encoder::new(w, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut pw = enc.write_header().map_err(std::io::Error::other)?;
            pw.write_image_data(&self.data).map_err(std::io::Error::other)?;
            pw.finish().map_err(std::io::Error::other)
        })
    }
}

/// Which axes a top view shows (horizontal to the right, vertical up in the picture).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TopView {
    /// Network frame (x left, y up, z forward): right = −x, up = z.
    #[default]
    Network,
    /// Velodyne (x forward, y left, z up): right = −y, up = x.
    Velodyne,
    /// Camera (x right, y down, z forward; KITTI poses): right = x, up = z.
    Camera,
}

impl TopView {
    /// (right, up) in metres.
    pub fn project(self, p: [f64; 3]) -> [f64; 2] {
        match self {
            TopView::Network => [-p[0], p[2]],
            TopView::Velodyne => [-p[1], p[0]],
            TopView::Camera => [p[0], p[2]],
        }
    }
}

/// A square region of the top view in metres: centre and half side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extent {
    /// Centre as (right, up) of [`TopView::project`] (metres).
    pub center: [f64; 2],
    /// Half the side (metres).
    pub half_side: f64,
}

impl Extent {
    /// The smallest square holding [lo, hi] per axis, grown by `margin` (a fraction).
    pub fn covering(lo: [f64; 2], hi: [f64; 2], margin: f64) -> Extent {
        let half = 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3) * (1.0 + margin);
        Extent { center: [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])], half_side: half }
    }
}

/// Maps view metres to pixels with equal scale on both axes (y grows downwards).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mapping {
    extent: Extent,
    size: u32,
}

impl Mapping {
    pub(crate) fn new(extent: Extent, size: u32) -> Self {
        Mapping { extent, size }
    }
    pub(crate) fn px_per_m(&self) -> f64 {
        self.size as f64 / (2.0 * self.extent.half_side)
    }
    pub(crate) fn to_px(self, v: [f64; 2]) -> [f64; 2] {
        let s = self.px_per_m();
        let (c, h) = (self.extent.center, self.extent.half_side);
        [(v[0] - (c[0] - h)) * s, ((c[1] + h) - v[1]) * s]
    }
}

/// Label scale for a picture of this size (font pixels per image pixel).
pub(crate) fn text_scale(size: u32) -> u32 {
    (size / 500).max(1)
}

/// A 1-2-5 length near a fifth of the view, bottom-left, with its label ("10 m").
pub(crate) fn draw_scale_bar(img: &mut Image, map: &Mapping) {
    let target = img.width as f64 / 5.0 / map.px_per_m();
    let pow = 10f64.powf(target.log10().floor());
    let len = [5.0, 2.0, 1.0].iter().map(|m| m * pow).find(|l| *l <= target).unwrap_or(pow);
    let px = (len * map.px_per_m()).round() as u32;
    let s = text_scale(img.width);
    let (x0, y0) = (10 * s as i64, img.height as i64 - 12 * s as i64);
    img.fill_rect(x0, y0, px, 2 * s, BLACK);
    img.fill_rect(x0, y0 - 3 * s as i64, s, 8 * s, BLACK);
    img.fill_rect(x0 + px as i64 - s as i64, y0 - 3 * s as i64, s, 8 * s, BLACK);
    let label = if len >= 1.0 { format!("{len} m") } else { format!("{len:.2} m") };
    font::draw_text(img, x0, y0 - 12 * s as i64, &label, s, BLACK);
}

/// A white box top-left with one coloured square and label per entry.
pub(crate) fn draw_legend(img: &mut Image, entries: &[(&str, [u8; 3])]) {
    let s = text_scale(img.width);
    let line = 12 * s;
    let w = entries.iter().map(|(t, _)| font::text_width(t, s)).max().unwrap_or(0) + 22 * s;
    let h = entries.len() as u32 * line + 6 * s;
    let (x0, y0) = (8 * s as i64, 8 * s as i64);
    img.fill_rect(x0 - s as i64, y0 - s as i64, w + 2 * s, h + 2 * s, BLACK);
    img.fill_rect(x0, y0, w, h, WHITE);
    for (i, (text, color)) in entries.iter().enumerate() {
        let y = y0 + 4 * s as i64 + (i as u32 * line) as i64;
        img.fill_rect(x0 + 4 * s as i64, y, 8 * s, 7 * s, *color);
        font::draw_text(img, x0 + 16 * s as i64, y, text, s, BLACK);
    }
}

#[cfg(test)]
mod tests;
