//! What the readers return: coordinates at the file's own precision, turned
//! into float32 clouds here (with the coordinate limit and, for large
//! georeferenced coordinates, a shift to a local origin).

use std::path::Path;

use super::limits::MAX_COORDINATE;
use crate::{Error, Result};

/// A point cloud: coordinates in the frame of the file, plus a per-point
/// intensity/reflectance when the file has one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cloud {
    /// x, y, z (metres, the file's frame).
    pub points: Vec<[f32; 3]>,
    /// Same length as `points` when present.
    pub intensity: Option<Vec<f32>>,
}

impl Cloud {
    /// Points in the cloud.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// Whether the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// A point cloud in float64, as a float64 source (LAS, npy/PCD/PLY doubles)
/// stores it: UTM coordinates keep their centimetres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cloud64 {
    /// x, y, z (metres, the file's frame).
    pub points: Vec<[f64; 3]>,
    /// Same length as `points` when present.
    pub intensity: Option<Vec<f32>>,
}

/// Coordinates as the file stores them.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Coords {
    F32(Vec<[f32; 3]>),
    F64(Vec<[f64; 3]>),
}

/// A reader's output before it becomes a [`Cloud`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RawCloud {
    pub coords: Coords,
    pub intensity: Option<Vec<f32>>,
    /// One-line notes for the user (e.g. PLY faces ignored).
    pub notices: Vec<String>,
}

impl RawCloud {
    pub fn len(&self) -> usize {
        match &self.coords {
            Coords::F32(p) => p.len(),
            Coords::F64(p) => p.len(),
        }
    }

    /// Refuses a finite coordinate beyond [`MAX_COORDINATE`] (NaN and inf are
    /// kept: [`super::drop_non_finite`] counts and drops them).
    pub fn check_magnitude(&self, path: &Path) -> Result<()> {
        let too_big = |i: usize, c: f64| {
            Error::file(
                path,
                format!(
                    "point {i} has coordinate {c:e}, beyond the {MAX_COORDINATE:e} m limit of float32 distances \
                     (see io::MAX_COORDINATE)"
                ),
            )
        };
        match &self.coords {
            Coords::F32(p) => match p.iter().position(|q| q.iter().any(|c| c.is_finite() && c.abs() as f64 > MAX_COORDINATE)) {
                Some(i) => Err(too_big(i, p[i].iter().map(|c| *c as f64).find(|c| c.abs() > MAX_COORDINATE).unwrap_or(0.0))),
                None => Ok(()),
            },
            Coords::F64(p) => match p.iter().position(|q| q.iter().any(|c| c.is_finite() && c.abs() > MAX_COORDINATE)) {
                Some(i) => Err(too_big(i, p[i].iter().copied().find(|c| c.abs() > MAX_COORDINATE).unwrap_or(0.0))),
                None => Ok(()),
            },
        }
    }

    /// Float32 points minus `origin` (subtracted in float64 first).
    pub fn into_cloud(self, origin: [f64; 3]) -> Cloud {
        let points = match self.coords {
            Coords::F32(p) if origin == [0.0; 3] => p,
            Coords::F32(p) => p.iter().map(|q| shift(q.map(f64::from), origin)).collect(),
            Coords::F64(p) => p.iter().map(|q| shift(*q, origin)).collect(),
        };
        Cloud { points, intensity: self.intensity }
    }

    pub fn into_cloud64(self) -> Cloud64 {
        let points = match self.coords {
            Coords::F32(p) => p.iter().map(|q| q.map(f64::from)).collect(),
            Coords::F64(p) => p,
        };
        Cloud64 { points, intensity: self.intensity }
    }

    /// Mean of the finite points, in float64 (`[0; 3]` when there are none).
    pub fn centroid(&self) -> [f64; 3] {
        let mut sum = [0f64; 3];
        let mut n = 0u64;
        let mut add = |q: [f64; 3]| {
            if q.iter().all(|c| c.is_finite()) {
                for k in 0..3 {
                    sum[k] += q[k];
                }
                n += 1;
            }
        };
        match &self.coords {
            Coords::F32(p) => p.iter().for_each(|q| add(q.map(f64::from))),
            Coords::F64(p) => p.iter().for_each(|q| add(*q)),
        }
        if n == 0 {
            return [0.0; 3];
        }
        sum.map(|s| s / n as f64)
    }

    /// Largest finite coordinate magnitude.
    pub fn max_magnitude(&self) -> f64 {
        let m = |c: f64| if c.is_finite() { c.abs() } else { 0.0 };
        match &self.coords {
            Coords::F32(p) => p.iter().flatten().map(|c| m(*c as f64)).fold(0.0, f64::max),
            Coords::F64(p) => p.iter().flatten().map(|c| m(*c)).fold(0.0, f64::max),
        }
    }
}

fn shift(q: [f64; 3], origin: [f64; 3]) -> [f32; 3] {
    [(q[0] - origin[0]) as f32, (q[1] - origin[1]) as f32, (q[2] - origin[2]) as f32]
}
