//! halflow: HALFlow 3D scene flow on hand-written WGSL compute kernels (wgpu).
//!
//! Scene flow is the 3-D motion of every point between two point clouds
//! (two LiDAR scans, PC1 then PC2): for each PC1 point, the vector in metres
//! that takes it to where its surface is in PC2. This crate runs the HALFlow
//! network (Wang et al., *Hierarchical Attention Learning of Scene Flow in 3D
//! Point Clouds*, IEEE TIP 2021) through wgpu on any Vulkan GPU, or on the
//! CPU with Mesa lavapipe, and builds on it: flow for every row of a scan,
//! LiDAR odometry, the paper's metrics, a LiDAR simulator. The `halflow`
//! command line and the Python binding are thin layers over this library.
//!
//! # Frames
//!
//! The network works in its own frame, x left, y up, z forward
//! ([`io::Frame::Net`]); KITTI scans and recordings are in the Velodyne
//! frame, x forward, y left, z up ([`io::Frame::Velodyne`]). [`Engine`] takes
//! and returns the network frame; [`scan_pipeline`] converts both ways.
//!
//! # Layers
//!
//! Top to bottom, each depending only on those below it:
//!
//! - [`scan_pipeline`]: whole scans as `halflow flow` and `halflow odometry`
//!   treat them: non-finite rows, the region, several network passes, 3-NN
//!   interpolation to every row, the geometric refinement ([`refine`]) and
//!   a pose chain; its pieces are in [`scan_flow`].
//! - [`Engine`] ([`engine`]), the facade: two clouds in, the flow of n0
//!   sampled PC1 points out (input sampling and centring: [`prepare`]).
//! - [`model`]: HALFlow as a graph of ops for a [`Preset`], from [`Weights`].
//! - [`graph`]: the graph IR, its planner and the GPU executor.
//! - [`kernels`]: one WGSL compute kernel per op, each with a CPU reference.
//! - [`gpu`]: adapter and device, buffer pool, launches, readback.
//!
//! Pure services ([`odometry`], [`eval`], [`refine`], [`sim`], [`viz`]) and
//! formats ([`io`], [`recording`], [`weights`]) never touch the GPU.
//!
//! # Examples
//!
//! [`Engine::flow`] on two generated clouds with the embedded default weights
//! ([`default_weights()`]): a wall 10 m ahead (network frame) that comes 0.5 m
//! closer. The engine picks the adapter named by `HALFLOW_ADAPTER`
//! (`scripts/test.sh` sets `llvmpipe`), else the best one.
//!
//! ```
//! use halflow::{default_weights, Engine, EngineOptions, FlowOptions};
//! # fn main() -> halflow::Result<()> {
//! let engine = Engine::new(&default_weights(), &EngineOptions::default())?;
//! let pc1: Vec<[f32; 3]> =
//!     (0..4000).map(|i| [(i % 80) as f32 * 0.1 - 4.0, (i / 80) as f32 * 0.05 - 1.0, 10.0]).collect();
//! let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0], p[1], p[2] - 0.5]).collect();
//! let out = engine.flow(&pc1, &pc2, &FlowOptions::default())?;
//! // The ft3d preset samples N = 8192 points of each cloud (repeating points
//! // of smaller clouds) and predicts flow for the first n0 = 2048.
//! assert_eq!(out.points.len(), engine.preset().n0);
//! assert_eq!(out.flow.len(), 2048);
//! assert!(out.pc1_rows.iter().all(|&r| r < pc1.len()));
//! # Ok(()) }
//! ```
//!
//! A whole KITTI scan pair (Velodyne frame, 124,668 points) through
//! [`scan_pipeline::scan_flow`], as `halflow flow --refine off` computes it:
//! one flow row per PC1 row, NaN outside the region the network sees.
//!
//! ```
//! use halflow::scan_pipeline::{scan_flow, ScanFlowOptions};
//! # fn main() -> halflow::Result<()> {
//! let engine = halflow::Engine::new(&halflow::default_weights(), &Default::default())?;
//! let scan = |name: &str| {
//!     let path = format!("{}/data/kitti-00/{name}", env!("CARGO_MANIFEST_DIR"));
//!     halflow::io::read_cloud(path.as_ref()).map(|cloud| cloud.points)
//! };
//! let (pc1, pc2) = (scan("000000.bin")?, scan("000001.bin")?);
//! let out = scan_flow(&engine, &pc1, &pc2, &ScanFlowOptions::default().network_only())?;
//! assert_eq!(out.flow.len(), pc1.len());
//! assert_eq!(out.kept, out.from_network + out.interpolated);
//! assert_eq!(out.flow.iter().filter(|f| f[0].is_finite()).count(), out.kept);
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod rng;

#[cfg(feature = "default-weights")]
pub mod default_weights;
pub mod engine;
pub mod prepare;
pub mod scan_flow;
pub mod scan_pipeline;

pub mod gpu;
pub mod graph;
pub mod kernels;
pub mod model;

pub mod io;
pub mod recording;
pub mod weights;

pub mod eval;
pub mod odometry;
pub mod refine;
pub mod sim;
pub mod viz;

#[cfg(feature = "default-weights")]
pub use default_weights::default_weights;
pub use engine::{Engine, EngineOptions, FlowOptions, FlowResult, Level, Sampling};
pub use error::{Error, Result};
pub use model::Preset;
pub use weights::Weights;
