//! Large (georeferenced) coordinates: two clouds moved to one local origin in
//! float64 before they become float32.
//!
//! At UTM northings (~4.9e6 m) a float32 step is 0.5 m, so converting the
//! file's coordinates straight to float32 would put the points on a 0.5 m
//! grid. When either cloud reaches beyond [`LOCAL_ORIGIN_BEYOND`], both are
//! read in float64 and PC1's float64 centroid is subtracted from both before
//! the conversion; the caller adds it back when it writes points (flow
//! vectors are differences and need no correction). Clouds closer to the
//! origin than that (every LiDAR scan in its sensor frame) are left as they
//! are, so their results do not change.

use std::path::Path;

use super::{read_raw, Cloud};
use crate::Result;

/// Coordinates (metres) beyond which the pair is moved to a local origin:
/// there a float32 step is 1 mm and growing.
pub const LOCAL_ORIGIN_BEYOND: f64 = 1e4;

/// Two clouds in one local frame: file coordinates minus `origin`.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalPair {
    /// The first cloud, relative to `origin`.
    pub pc1: Cloud,
    /// The second cloud, relative to `origin`.
    pub pc2: Cloud,
    /// Subtracted from both files' coordinates (float64); `[0; 3]` when the
    /// clouds were near the origin already.
    pub origin: [f64; 3],
}

impl LocalPair {
    /// Whether the clouds were moved.
    pub fn shifted(&self) -> bool {
        self.origin != [0.0; 3]
    }
}

/// Reads `pc1` and `pc2` (any format of [`super::read_cloud`]) and, when
/// their coordinates are large, moves both to PC1's float64 centroid.
pub fn read_pair_local(pc1: &Path, pc2: &Path) -> Result<LocalPair> {
    let (a, b) = (read_raw(pc1)?, read_raw(pc2)?);
    let large = a.max_magnitude().max(b.max_magnitude()) > LOCAL_ORIGIN_BEYOND;
    let origin = if large { a.centroid() } else { [0.0; 3] };
    Ok(LocalPair { pc1: a.into_cloud(origin), pc2: b.into_cloud(origin), origin })
}
