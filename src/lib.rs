//! halflow: HALFlow 3D scene flow on hand-written WGSL compute kernels (wgpu).
//!
//! Layers, top to bottom (each depends only on those below it):
//! `engine` (facade) → [`model`] → [`graph`] → [`kernels`] → [`gpu`];
//! pure services ([`odometry`], [`eval`], [`sim`], [`viz`]) and formats
//! ([`io`], [`recording`], [`weights`]) never touch the GPU.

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
