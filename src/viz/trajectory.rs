//! Top view of a trajectory against ground truth.

use super::{draw_legend, draw_scale_bar, Extent, Image, Mapping, TopView, WHITE};
use crate::{Error, Result};

/// The ground-truth path (dark grey).
pub const GT_COLOR: [u8; 3] = [40, 40, 40];
/// The estimated path (red).
pub const EST_COLOR: [u8; 3] = [220, 30, 30];
const START_COLOR: [u8; 3] = [20, 160, 40];

/// How to draw [`trajectory_plot`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryOptions {
    /// Side of the square picture in pixels.
    pub size: u32,
    /// Frame of the positions: `Camera` for KITTI poses, `Velodyne` for LiDAR poses.
    pub view: TopView,
    /// Line half width in pixels.
    pub line_radius: u32,
}

impl Default for TrajectoryOptions {
    fn default() -> Self {
        TrajectoryOptions { size: 1200, view: TopView::Camera, line_radius: 1 }
    }
}

/// Top view of `est` (red) and, if given, `gt` (dark grey), equal axes, both fully
/// visible, start marked green, legend and scale bar. Positions in metres.
pub fn trajectory_plot(gt: Option<&[[f64; 3]]>, est: &[[f64; 3]], opts: &TrajectoryOptions) -> Result<Image> {
    if est.is_empty() {
        return Err(Error::invalid("trajectory plot: no estimated positions"));
    }
    if opts.size < 64 {
        return Err(Error::invalid(format!("trajectory plot: size {} is below 64 pixels", opts.size)));
    }
    let all: Vec<[f64; 2]> = est
        .iter()
        .chain(gt.unwrap_or(&[]).iter())
        .map(|p| opts.view.project(*p))
        .filter(|v| v[0].is_finite() && v[1].is_finite())
        .collect();
    let lo = all.iter().fold([f64::INFINITY; 2], |a, v| [a[0].min(v[0]), a[1].min(v[1])]);
    let hi = all.iter().fold([f64::NEG_INFINITY; 2], |a, v| [a[0].max(v[0]), a[1].max(v[1])]);
    if all.is_empty() {
        return Err(Error::invalid("trajectory plot: no finite positions"));
    }
    // A 1 m minimum keeps a standing-still trajectory from dividing by zero.
    let mut extent = Extent::covering(lo, hi, 0.15);
    extent.half_side = extent.half_side.max(1.0);
    let map = Mapping::new(extent, opts.size);
    let mut img = Image::new(opts.size, opts.size, WHITE);
    let mut polyline = |pts: &[[f64; 3]], color: [u8; 3]| {
        let px: Vec<[f64; 2]> = pts.iter().map(|p| map.to_px(opts.view.project(*p))).collect();
        if px.len() == 1 {
            img.dot(px[0][0] as i64, px[0][1] as i64, opts.line_radius, color, 1.0);
        }
        for w in px.windows(2) {
            img.line(w[0], w[1], opts.line_radius, color, 1.0);
        }
    };
    let mut legend = Vec::new();
    if let Some(gt) = gt {
        polyline(gt, GT_COLOR);
        legend.push(("GROUND TRUTH", GT_COLOR));
    }
    polyline(est, EST_COLOR);
    legend.push(("ESTIMATE", EST_COLOR));
    legend.push(("START", START_COLOR));
    let start = map.to_px(opts.view.project(est[0]));
    img.dot(start[0] as i64, start[1] as i64, 3 + 2 * opts.line_radius, START_COLOR, 1.0);
    draw_legend(&mut img, &legend);
    draw_scale_bar(&mut img, &map);
    Ok(img)
}
