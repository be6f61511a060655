//! Top view of a scene-flow pair.

use super::{draw_legend, draw_scale_bar, Extent, Image, Mapping, TopView, WHITE};
use crate::{Error, Result};

/// PC1's points (blue).
pub const PC1_COLOR: [u8; 3] = [20, 60, 230];
/// PC2's points (green).
pub const PC2_COLOR: [u8; 3] = [20, 160, 40];
/// PC1 + flow (red): on PC2's points where the flow is right.
pub const FLOWED_COLOR: [u8; 3] = [230, 25, 25];
/// PC1 + flow of the points the refinement found moving.
pub const MOVING_COLOR: [u8; 3] = [200, 0, 200];
const LINE_COLOR: [u8; 3] = [240, 150, 150];

/// How to draw [`bird_eye_flow`].
#[derive(Clone, Debug, PartialEq)]
pub struct BirdEyeOptions {
    /// Side of the square picture in pixels.
    pub size: u32,
    /// Which axes are drawn (the clouds' frame).
    pub view: TopView,
    /// Region shown; None: robust bounds of PC1 and PC2 (see `percentile`).
    pub extent: Option<Extent>,
    /// Auto extent keeps the `percentile`..(100 − `percentile`) % range per axis, so a few
    /// far returns do not shrink the scene to a dot.
    pub percentile: f64,
    /// Dot half side in pixels (0: one pixel).
    pub dot_radius: u32,
    /// Opacity of each dot; below 1 dense regions read darker than sparse ones.
    pub alpha: f32,
    /// Draw a thin line PC1 → PC1 + flow for every n-th point (0: none).
    pub flow_lines_every: usize,
    /// One flag per PC1 point: these are drawn moved in magenta, last (the
    /// moving points of a refined flow).
    pub moving: Option<Vec<bool>>,
}

impl Default for BirdEyeOptions {
    fn default() -> Self {
        BirdEyeOptions {
            size: 1600,
            view: TopView::Network,
            extent: None,
            percentile: 1.0,
            dot_radius: 0,
            alpha: 0.8,
            flow_lines_every: 0,
            moving: None,
        }
    }
}

fn percentile_bounds(values: &mut [f64], pct: f64) -> (f64, f64) {
    values.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| values[((q / 100.0) * (values.len() - 1) as f64).round() as usize];
    (at(pct.clamp(0.0, 50.0)), at(100.0 - pct.clamp(0.0, 50.0)))
}

/// The square region showing the robust bounds of `clouds` in the view, 5 % margin.
pub fn auto_extent(clouds: &[&[[f32; 3]]], view: TopView, percentile: f64) -> Option<Extent> {
    let pts: Vec<[f64; 2]> = clouds
        .iter()
        .flat_map(|c| c.iter())
        .map(|p| view.project([p[0] as f64, p[1] as f64, p[2] as f64]))
        .filter(|v| v[0].is_finite() && v[1].is_finite())
        .collect();
    if pts.is_empty() {
        return None;
    }
    let (x0, x1) = percentile_bounds(&mut pts.iter().map(|v| v[0]).collect::<Vec<_>>(), percentile);
    let (y0, y1) = percentile_bounds(&mut pts.iter().map(|v| v[1]).collect::<Vec<_>>(), percentile);
    Some(Extent::covering([x0, y0], [x1, y1], 0.05))
}

/// Top view of PC1 (blue), PC2 (green) and PC1 + flow (red), drawn in that order of
/// depth (PC2 first, flowed last, so the prediction stays visible), with a legend and a
/// scale bar. `pc1_plus_flow` must have PC1's length.
pub fn bird_eye_flow(pc1: &[[f32; 3]], pc2: &[[f32; 3]], pc1_plus_flow: &[[f32; 3]], opts: &BirdEyeOptions) -> Result<Image> {
    if pc1_plus_flow.len() != pc1.len() {
        return Err(Error::invalid(format!(
            "bird's-eye view: {} flowed points for {} points of PC1",
            pc1_plus_flow.len(),
            pc1.len()
        )));
    }
    if opts.size < 64 {
        return Err(Error::invalid(format!("bird's-eye view: size {} is below 64 pixels", opts.size)));
    }
    let extent = opts
        .extent
        .or_else(|| auto_extent(&[pc1, pc2], opts.view, opts.percentile))
        .unwrap_or(Extent { center: [0.0, 0.0], half_side: 10.0 });
    let map = Mapping::new(extent, opts.size);
    let mut img = Image::new(opts.size, opts.size, WHITE);
    let px = |p: &[f32; 3]| map.to_px(opts.view.project([p[0] as f64, p[1] as f64, p[2] as f64]));
    if opts.flow_lines_every > 0 {
        for (a, b) in pc1.iter().zip(pc1_plus_flow).step_by(opts.flow_lines_every) {
            img.line(px(a), px(b), 0, LINE_COLOR, opts.alpha);
        }
    }
    if opts.moving.as_ref().is_some_and(|m| m.len() != pc1.len()) {
        return Err(Error::invalid(format!("bird's-eye view: moving flags for {} points of PC1", pc1.len())));
    }
    let moving = |i: usize| opts.moving.as_ref().is_some_and(|m| m[i]);
    let flowed: Vec<[f32; 3]> = (0..pc1.len()).filter(|&i| !moving(i)).map(|i| pc1_plus_flow[i]).collect();
    let moved: Vec<[f32; 3]> = (0..pc1.len()).filter(|&i| moving(i)).map(|i| pc1_plus_flow[i]).collect();
    for (cloud, color) in [(pc2, PC2_COLOR), (pc1, PC1_COLOR), (&flowed[..], FLOWED_COLOR), (&moved[..], MOVING_COLOR)] {
        for p in cloud {
            let [x, y] = px(p);
            if x.is_finite() && y.is_finite() {
                img.dot(x.floor() as i64, y.floor() as i64, opts.dot_radius, color, opts.alpha);
            }
        }
    }
    let mut legend = vec![("PC1", PC1_COLOR), ("PC2", PC2_COLOR), ("PC1+FLOW", FLOWED_COLOR)];
    if opts.moving.is_some() {
        legend.push(("MOVING", MOVING_COLOR));
    }
    draw_legend(&mut img, &legend);
    draw_scale_bar(&mut img, &map);
    Ok(img)
}
