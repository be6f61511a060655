//! Helpers shared by the subcommands: weights, presets, frames, outputs.

use std::path::Path;

use halflow::io::{self, Frame};
use halflow::scan_flow::Region;
use std::path::PathBuf;

use halflow::kernels::fps::FPS_MAX_POINTS;
use halflow::weights::Weights;
use halflow::{Engine, EngineOptions, Error, Preset, Result};

/// Largest N of `--preset N`: its N/4 layer-0 points go through farthest point sampling.
pub const MAX_PRESET_POINTS: usize = 4 * FPS_MAX_POINTS as usize;

/// `--refine`: the geometric refinement of the network's flow, on or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RefineArg {
    /// Ego-motion by registration, moving objects, flow for every point.
    On,
    /// The network's flow alone.
    Off,
}

/// Frame names on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum FrameArg {
    /// KITTI Velodyne: x forward, y left, z up.
    Velodyne,
    /// Network frame: x left, y up, z forward.
    Net,
}

impl From<FrameArg> for Frame {
    fn from(f: FrameArg) -> Frame {
        match f {
            FrameArg::Velodyne => Frame::Velodyne,
            FrameArg::Net => Frame::Net,
        }
    }
}

impl FrameArg {
    /// The format registry's default: `.bin` scans and LAS/LAZ are Velodyne-like
    /// (z up); other files are taken as network frame.
    pub fn default_for(path: &Path) -> Frame {
        io::default_frame(path)
    }
}

/// The options every command that runs the network shares.
#[derive(clap::Args, Clone, Debug)]
pub struct EngineArgs {
    /// Weights (.safetensors, weights-format/); default: the built-in weights,
    /// trained on simulated LiDAR and flying-objects data (weights/README.md).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// ft3d (8192 points), kitti (16384) or a point count N (a multiple of 4, 4096..=32768).
    #[arg(long, default_value = "ft3d")]
    pub preset: String,
    /// Adapter name substring (default: HALFLOW_ADAPTER, else the best adapter).
    #[arg(long)]
    pub adapter: Option<String>,
}

impl EngineArgs {
    /// The preset, refused here (with the limit) when the GPU kernels cannot take it.
    pub fn preset(&self) -> Result<Preset> {
        let preset = Preset::parse(&self.preset)?;
        if preset.n > MAX_PRESET_POINTS {
            return Err(Error::invalid(format!(
                "--preset {}: at most {MAX_PRESET_POINTS} points per cloud (N/4 = {} layer-0 points, but the GPU's farthest \
                 point sampling takes at most {FPS_MAX_POINTS})",
                self.preset, preset.n0
            )));
        }
        Ok(preset)
    }

    /// Loads the weights and builds the engine.
    pub fn engine(&self) -> Result<Engine> {
        let preset = self.preset()?;
        let weights = match &self.weights {
            Some(p) => Weights::load(p)?,
            None => built_in_weights()?,
        };
        Engine::new(&weights, &EngineOptions { preset, adapter: self.adapter.clone(), ..Default::default() })
    }
}

/// The embedded default weights.
#[cfg(feature = "default-weights")]
fn built_in_weights() -> Result<Weights> {
    Ok(halflow::default_weights())
}

/// Why this build has no default weights (`scripts/device-prepare.sh` builds it so).
#[cfg(not(feature = "default-weights"))]
fn built_in_weights() -> Result<Weights> {
    Err(Error::invalid(
        "this halflow was built without its default weights (cargo feature `default-weights` off): pass --weights FILE",
    ))
}

/// Bird's-eye PNG of PC1 (blue), PC2 (green) and PC1 + flow (red), network
/// frame, rows with NaN flow left out.
pub fn write_viz(path: &Path, pc1: &[[f32; 3]], pc2: &[[f32; 3]], flow: &[[f32; 3]], moving: Option<&[bool]>) -> Result<()> {
    use halflow::viz::{bird_eye_flow, BirdEyeOptions};
    let keep: Vec<usize> = (0..pc1.len()).filter(|&i| flow[i][0].is_finite()).collect();
    let p1: Vec<[f32; 3]> = keep.iter().map(|&i| pc1[i]).collect();
    let moved: Vec<[f32; 3]> = keep.iter().map(|&i| [0, 1, 2].map(|k| pc1[i][k] + flow[i][k])).collect();
    let opts = BirdEyeOptions { moving: moving.map(|m| keep.iter().map(|&i| m[i]).collect()), ..Default::default() };
    bird_eye_flow(&p1, pc2, &moved, &opts)?.save_png(path)
}

/// `--sampled` rows (x, y, z, fx, fy, fz) to `.npy` (N, 6) or raw `.bin`;
/// `.ply` shows the points moved by their flow.
pub fn write_sampled(path: &Path, rows: &[[f32; 6]]) -> Result<()> {
    let flat = rows.as_flattened();
    match ext(path).as_str() {
        "npy" => io::write_npy_f32_matrix(path, flat, 6),
        "bin" => io::write_bin_f32(path, flat),
        _ => {
            let pts: Vec<[f32; 3]> = rows.iter().map(|r| [r[0], r[1], r[2]]).collect();
            let flow: Vec<[f32; 3]> = rows.iter().map(|r| [r[3], r[4], r[5]]).collect();
            write_flow(path, &pts, &[], &flow, None, false)
        }
    }
}

fn ext(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Flow per PC1 row to `.npy` (N, 3), `.bin` (raw f32) or `.ply` (PC1 + flow
/// coloured by magnitude; with `layers` also PC1 blue and PC2 green).
/// Flow to `.npy` / `.bin` (one row per PC1 row), or `.ply`: PC1 + flow
/// coloured by magnitude, with a `label` property when `labels` are given
/// (one per PC1 row) and PC1 (blue) and PC2 (green) as layers with `layers`.
pub fn write_flow(
    path: &Path,
    pc1: &[[f32; 3]],
    pc2: &[[f32; 3]],
    flow: &[[f32; 3]],
    labels: Option<&[u8]>,
    layers: bool,
) -> Result<()> {
    match ext(path).as_str() {
        "npy" => io::write_npy_f32(path, flow),
        "bin" => io::write_bin_f32(path, flow.as_flattened()),
        "ply" => {
            let keep: Vec<usize> = (0..pc1.len()).filter(|&i| flow[i][0].is_finite()).collect();
            let (moved, colors): (Vec<[f32; 3]>, Vec<[u8; 3]>) = keep
                .iter()
                .map(|&i| {
                    let (p, f) = (pc1[i], flow[i]);
                    let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
                    ([p[0] + f[0], p[1] + f[1], p[2] + f[2]], magnitude_color(m))
                })
                .unzip();
            let kept_labels: Option<Vec<u8>> = labels.map(|l| keep.iter().map(|&i| l[i]).collect());
            let blue = vec![[20u8, 60, 230]; pc1.len()];
            let green = vec![[20u8, 160, 40]; pc2.len()];
            let mut l = vec![io::PlyLayer { points: &moved, colors: &colors, labels: kept_labels.as_deref() }];
            if layers {
                l.push(io::PlyLayer { points: pc1, colors: &blue, labels: None });
                l.push(io::PlyLayer { points: pc2, colors: &green, labels: None });
            }
            io::write_ply(path, &l)
        }
        _ => io::output_format(path).and_then(|f| Err(Error::file(path, format!("no flow writer for .{}", f.ext)))),
    }
}

/// Flow magnitude to colour: 0 m dark blue → 1 m and above yellow (viridis-like ramp).
fn magnitude_color(m: f32) -> [u8; 3] {
    let t = m.clamp(0.0, 1.0);
    let lerp = |a: f32, b: f32| (a + (b - a) * t) as u8;
    [lerp(68.0, 253.0), lerp(1.0, 231.0), lerp(84.0, 37.0)]
}

/// A cloud with fewer than 3 points inside the region ([`Region::shortfall`])
/// is an error naming the file, and the options (`hints`) that move or widen
/// the region. `net`: its points in the network frame, read in `frame`.
pub fn check_region(name: &Path, net: &[[f32; 3]], frame: Frame, region: Region, hints: &str) -> Result<()> {
    match region.shortfall(net, frame) {
        None => Ok(()),
        Some(why) => Err(Error::file(name, format!("{why}: try {hints}"))),
    }
}
