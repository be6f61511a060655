//! The library facade: [`Engine`] owns a device and the planned network, and
//! turns two raw clouds into scene flow.
//!
//! ```
//! use halflow::{default_weights, Engine, EngineOptions, FlowOptions, Sampling};
//! # fn main() -> halflow::Result<()> {
//! // Weights::load(path) for a converted checkpoint; here the built-in (synthetic) set.
//! let engine = Engine::new(&default_weights(), &EngineOptions::default())?;
//! // Two clouds in the network frame (x left, y up, z forward), any size:
//! // a wall 10 m ahead that moves 0.5 m closer.
//! let pc1: Vec<[f32; 3]> = (0..9000).map(|i| [(i % 100) as f32 * 0.1 - 5.0, (i / 100) as f32 * 0.03, 10.0]).collect();
//! let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0], p[1], p[2] - 0.5]).collect();
//! let out = engine.flow(&pc1, &pc2, &FlowOptions { sampling: Sampling::Random { seed: 1 }, all_levels: true })?;
//! assert_eq!(out.points.len(), 2048); // the ft3d preset's n0 sampled PC1 points
//! assert_eq!(out.flow.len(), 2048);
//! assert_eq!(out.coarse.len(), 3); // levels 1-3: 1024, 256, 64 points
//! # Ok(()) }
//! ```

use std::time::Duration;

use crate::gpu::{Gpu, GpuOptions};
use crate::graph::gpu::{GpuGraph, HostTensor};
use crate::model::{self, names, ConvSource, Preset};
use crate::prepare::{centred, centroid, sample_indices};
use crate::rng::SplitMix64;
use crate::{Error, Result};

/// How [`Engine::new`] sets up: the network size, the device, the hang limit.
#[derive(Clone, Debug)]
pub struct EngineOptions {
    /// Input size and neighbourhoods; default [`Preset::FT3D`] (8192 points per cloud).
    pub preset: Preset,
    /// Adapter name substring (else `HALFLOW_ADAPTER`, else the best adapter).
    pub adapter: Option<String>,
    /// How long one forward pass may take before it counts as hung.
    pub timeout: Duration,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self { preset: Preset::FT3D, adapter: None, timeout: Duration::from_secs(120) }
    }
}

/// How the N network points are taken from each input cloud.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampling {
    /// Seeded random sampling (the released evaluation); see [`crate::prepare::sample_indices`].
    /// PC1 is drawn first, then PC2, from one generator seeded with `seed`.
    Random {
        /// The generator's seed: the same seed and clouds give the same sample.
        seed: u64,
    },
    /// Each cloud already has exactly N points in the order to use: the first
    /// n0 are the layer-0 centres (as the released graph is fed).
    AsGiven,
}

/// Options of one [`Engine::flow`] call; the default is seeded random sampling (seed 0), level 0 only.
#[derive(Clone, Debug)]
pub struct FlowOptions {
    /// How the network's N points are taken from each cloud.
    pub sampling: Sampling,
    /// Also return the coarser flows (levels 1-3).
    pub all_levels: bool,
}

impl Default for FlowOptions {
    fn default() -> Self {
        Self { sampling: Sampling::Random { seed: 0 }, all_levels: false }
    }
}

/// Flow at one level: points (input coordinates) and their flow vectors.
#[derive(Clone, Debug)]
pub struct Level {
    /// The level's PC1 points (input coordinates, network frame).
    pub points: Vec<[f32; 3]>,
    /// Their scene flow (metres, network frame).
    pub flow: Vec<[f32; 3]>,
}

/// What [`Engine::flow`] returns: n0 PC1 points with their flow, and optionally the coarser levels.
#[derive(Clone, Debug)]
pub struct FlowResult {
    /// The n0 PC1 points the network predicted flow for (input coordinates).
    pub points: Vec<[f32; 3]>,
    /// Their scene flow (metres, network frame).
    pub flow: Vec<[f32; 3]>,
    /// Row of PC1 each point came from.
    pub pc1_rows: Vec<usize>,
    /// Levels 1, 2, 3 (1024, 256, 64 points) when asked for.
    pub coarse: Vec<Level>,
    /// The centroid subtracted from both clouds.
    pub center: [f32; 3],
}

/// The network planned on one device with its weights uploaded: build it
/// once ([`Engine::new`]), then call [`Engine::flow`] per cloud pair.
pub struct Engine {
    gpu: Gpu,
    exec: GpuGraph,
    preset: Preset,
}

fn rows3(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

impl Engine {
    /// Picks the adapter, builds the graph for `opts.preset` and uploads the weights.
    pub fn new(weights: &dyn ConvSource, opts: &EngineOptions) -> Result<Engine> {
        let gpu = Gpu::new(&GpuOptions { adapter: opts.adapter.clone(), timeout: opts.timeout, ..Default::default() })?;
        Self::with_gpu(gpu, weights, opts.preset)
    }

    /// Like [`new`](Self::new) on an existing device.
    pub fn with_gpu(gpu: Gpu, weights: &dyn ConvSource, preset: Preset) -> Result<Engine> {
        let exec = GpuGraph::new(&gpu, model::build(preset, weights)?)?;
        Ok(Engine { gpu, exec, preset })
    }

    /// Like [`with_gpu`](Self::with_gpu) with every intermediate readable by
    /// [`run_raw`](Self::run_raw) (features, cost volumes: names as in
    /// `tests/golden/README.md`), to locate a mismatch. Uses more memory.
    pub fn with_gpu_debug(gpu: Gpu, weights: &dyn ConvSource, preset: Preset) -> Result<Engine> {
        let exec = GpuGraph::new(&gpu, model::build_debug(preset, weights)?)?;
        Ok(Engine { gpu, exec, preset })
    }

    /// The device the engine runs on.
    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }
    /// The network size the engine was built for.
    pub fn preset(&self) -> Preset {
        self.preset
    }
    /// The planned graph (for benchmarks and inspection).
    pub fn executor(&self) -> &GpuGraph {
        &self.exec
    }

    /// Network inputs (`xyz`, `centres0`), PC1's sampled rows and the centre.
    #[allow(clippy::type_complexity)] // one-off tuple, named in the doc line above
    pub fn prepare(
        &self,
        pc1: &[[f32; 3]],
        pc2: &[[f32; 3]],
        sampling: Sampling,
    ) -> Result<(Vec<f32>, Vec<f32>, Vec<usize>, [f32; 3])> {
        let Preset { n, n0, .. } = self.preset;
        for (name, pc) in [("PC1", pc1), ("PC2", pc2)] {
            if pc.is_empty() {
                return Err(Error::invalid(format!("{name} has no points")));
            }
            if pc.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(Error::invalid(format!("{name} has non-finite coordinates")));
            }
        }
        let (rows1, rows2) = match sampling {
            Sampling::AsGiven => {
                if pc1.len() != n || pc2.len() != n {
                    return Err(Error::invalid(format!(
                        "as-given input needs exactly {n} points per cloud, got {} and {}",
                        pc1.len(),
                        pc2.len()
                    )));
                }
                ((0..n).collect::<Vec<_>>(), (0..n).collect::<Vec<_>>())
            }
            Sampling::Random { seed } => {
                let mut rng = SplitMix64::new(seed);
                let r1 = sample_indices(pc1.len(), n, &mut rng);
                let r2 = sample_indices(pc2.len(), n, &mut rng);
                (r1, r2)
            }
        };
        let s1: Vec<[f32; 3]> = rows1.iter().map(|&i| pc1[i]).collect();
        let s2: Vec<[f32; 3]> = rows2.iter().map(|&i| pc2[i]).collect();
        let c = centroid(&s1);
        let (q1, q2) = (centred(&s1, c), centred(&s2, c));
        let mut xyz = q1.clone();
        xyz.extend_from_slice(&q2);
        let mut centres0 = q1[..n0 * 3].to_vec();
        centres0.extend_from_slice(&q2[..n0 * 3]);
        Ok((xyz, centres0, rows1[..n0].to_vec(), c))
    }

    /// Scene flow of PC1 towards PC2 (both in the network frame, any size).
    pub fn flow(&self, pc1: &[[f32; 3]], pc2: &[[f32; 3]], opts: &FlowOptions) -> Result<FlowResult> {
        let (xyz, centres0, pc1_rows, center) = self.prepare(pc1, pc2, opts.sampling)?;
        let levels = if opts.all_levels { 4 } else { 1 };
        let read: Vec<&str> = (0..levels).flat_map(|l| [names::FLOW[l], names::POINTS[l]]).collect();
        let out = self.exec.run(&self.gpu, &[(names::XYZ, &xyz), (names::CENTRES0, &centres0)], &read)?;
        let uncentre = |t: &HostTensor| -> Result<Vec<[f32; 3]>> {
            Ok(rows3(t.f32()?).into_iter().map(|p| [p[0] + center[0], p[1] + center[1], p[2] + center[2]]).collect())
        };
        let level = |l: usize| -> Result<Level> {
            Ok(Level { points: uncentre(&out[names::POINTS[l]])?, flow: rows3(out[names::FLOW[l]].f32()?) })
        };
        let coarse = (1..levels).map(level).collect::<Result<Vec<_>>>()?;
        let Level { points, flow } = level(0)?;
        Ok(FlowResult { points, flow, pc1_rows, coarse, center })
    }

    /// Runs the graph with the given prepared inputs and reads named outputs
    /// (tests and debugging: every intermediate of `model::build` is readable).
    pub fn run_raw(&self, xyz: &[f32], centres0: &[f32], read: &[&str]) -> Result<std::collections::HashMap<String, HostTensor>> {
        self.exec.run(&self.gpu, &[(names::XYZ, xyz), (names::CENTRES0, centres0)], read)
    }
}
