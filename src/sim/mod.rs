//! Synthetic LiDAR data with exact ground truth (SIMULATION.md).
//!
//! Two modes:
//! - [`SimMode::Street`]: a procedural street (flat road with lane markings,
//!   curbs and sidewalks, buildings with façade protrusions and gaps, poles,
//!   trees with porous crowns, walls, parked cars, moving cars both ways,
//!   pedestrians, and now and then a sharp turn at a four-way junction) seen
//!   by an HDL-64E-like sensor on a car that starts from standstill; written
//!   as a KITTI-style sequence with poses, scene flow and labels.
//! - [`SimMode::Flying`]: FlyingThings3D-like pairs of random shapes under
//!   random rigid motions, written in HPLFlowNet's layout.
//!
//! Ray casting is analytic (see [`geom`]), with static primitives in a 2-D
//! grid ([`grid`]), the ground as a rasterised height field ([`ground`]) and
//! moving objects tested brute force. All randomness is keyed by the seed
//! ([`random`]): same seed, same bytes, on any machine and thread count.

pub mod flying;
pub mod geom;
pub mod grid;
pub mod ground;
pub mod models;
pub mod output;
pub mod random;
pub mod road;
pub mod sensor;
pub mod statics;
pub mod world;
mod writer;

pub use flying::{flying_pair, FlyingConfig, FlyingPair};
pub use sensor::{scan_street, Hdl64, Scan};
pub use world::{MoverKind, MovingObject, Street, StreetConfig};
pub use writer::simulate;

/// Which kind of data to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimMode {
    /// KITTI-like HDL-64E scans of a street drive (Velodyne frame).
    Street,
    /// FlyingThings3D-like pairs of flying objects (network frame).
    Flying,
}

/// Everything `simulate` needs.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Street scans or flying pairs.
    pub mode: SimMode,
    /// Scans (street) or pairs (flying).
    pub frames: usize,
    /// Seed of everything random (same seed, same files).
    pub seed: u64,
    /// Azimuth columns per scan (2000 for an HDL-64E).
    pub columns: usize,
    /// Subtract KITTI's 0.205 degree from reported elevations.
    pub kitti_bias: bool,
    /// Street mode: cars driving on the road.
    pub moving_cars: usize,
    /// Street mode: people walking.
    pub pedestrians: usize,
    /// Flying mode: ray grid of the depth camera (columns).
    pub flying_width: usize,
    /// Flying mode: rows of the ray grid.
    pub flying_height: usize,
    /// Replace files of an earlier run in OUT instead of refusing.
    pub overwrite: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            mode: SimMode::Street,
            frames: 100,
            seed: 0,
            columns: 2000,
            kitti_bias: false,
            moving_cars: 6,
            pedestrians: 12,
            flying_width: 320,
            flying_height: 180,
            overwrite: false,
        }
    }
}

impl SimConfig {
    /// Refuses settings that cannot produce a sensible data set.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |m: String| Err(crate::Error::invalid(m));
        if self.frames == 0 {
            return bad("simulate: --frames must be at least 1".into());
        }
        if self.frames > 100_000 {
            return bad(format!("simulate: --frames {} is more than 100000", self.frames));
        }
        if self.mode == SimMode::Street && !(16..=20_000).contains(&self.columns) {
            return bad(format!("simulate: --columns {} is outside 16..=20000", self.columns));
        }
        if self.moving_cars > 200 || self.pedestrians > 1000 {
            return bad("simulate: at most 200 moving cars and 1000 pedestrians".into());
        }
        if self.mode == SimMode::Flying && !((8..=4096).contains(&self.flying_width) && (8..=4096).contains(&self.flying_height))
        {
            return bad(format!("simulate: flying image {}x{} is outside 8..=4096", self.flying_width, self.flying_height));
        }
        Ok(())
    }
}

/// What a run produced.
#[derive(Clone, Debug, Default)]
pub struct SimSummary {
    /// Scans or pairs written.
    pub frames: usize,
    /// Points over all frames.
    pub points_total: usize,
    /// Fewest points in one frame.
    pub points_min: usize,
    /// Most points in one frame.
    pub points_max: usize,
    /// Seconds spent ray casting (scans only, no file writing).
    pub cast_seconds: f64,
    /// Wall time of the whole run (seconds).
    pub total_seconds: f64,
    /// Path length driven by the ego car (street mode).
    pub distance_m: f64,
    /// Moving objects in the world (cars and pedestrians).
    pub moving_objects: usize,
    /// Turns of the main road.
    pub turns: usize,
}
