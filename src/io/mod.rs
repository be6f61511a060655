//! Point cloud, pose and calibration formats (pure Rust, no GPU).
//!
//! Readers: [`read_cloud`] dispatches on the extension (`.bin` KITTI Velodyne,
//! `.npy`, `.ply`, `.pcd`); [`read_poses`], [`read_calib_tr`],
//! [`read_calib_matrix`] read KITTI text files.
//! Writers ([`write_npy_f32`], [`write_bin_f32`], [`write_ply`],
//! [`write_poses`]) all go through [`atomic_write`], so a failed write never
//! leaves a partial file behind.

use std::io::Write;
use std::path::Path;

use crate::{Error, Result};

mod frame;
mod kitti_bin;
mod npy;
mod pcd;
mod ply;
pub mod poses;
mod scalar;

pub use frame::{net_to_velo, velo_to_net, Frame};
pub use kitti_bin::write_bin_f32;
pub use npy::{write_npy_f32, write_npy_f32_matrix};
pub use ply::{write_ply, PlyLayer};
pub use poses::{
    parse_calib_matrix, parse_calib_tr, parse_poses, read_calib_matrix, read_calib_tr, read_poses, write_poses, Pose,
};

/// Largest cloud any reader accepts. A 64-beam scan has ~120k points, so this
/// only stops corrupt headers (or the wrong file) from allocating gigabytes:
/// 50 M points are 600 MB of coordinates.
pub const MAX_POINTS: usize = 50_000_000;

/// Extensions [`read_cloud`] understands (listed in its error message).
pub const CLOUD_EXTENSIONS: &[&str] = &["bin", "npy", "ply", "pcd"];

/// A point cloud: coordinates in the frame of the file, plus a per-point
/// intensity/reflectance when the file has one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cloud {
    pub points: Vec<[f32; 3]>,
    /// Same length as `points` when present.
    pub intensity: Option<Vec<f32>>,
}

impl Cloud {
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Reads a point cloud, choosing the format by extension (case-insensitive):
/// - `.bin`: KITTI Velodyne, float32 little-endian x, y, z, reflectance;
/// - `.npy`: float32/float64 `(N, >=3)`; columns 0..3 are x, y, z and, when
///   there are 4 or more columns, column 3 is the intensity;
/// - `.ply`: ascii or binary_little_endian, `vertex` element with x, y, z;
/// - `.pcd`: ascii or binary (binary_compressed is not supported), fields x y z.
///
/// Errors: a missing file is [`Error::Io`] with the path; a file with zero
/// points, a malformed header or more than [`MAX_POINTS`] points is
/// [`Error::File`]. Non-finite coordinates are kept: see [`drop_non_finite`].
pub fn read_cloud(path: &Path) -> Result<Cloud> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    let cloud = match ext.as_str() {
        "bin" => kitti_bin::read(path)?,
        "npy" => npy::read(path)?,
        "ply" => ply::read(path)?,
        "pcd" => pcd::read(path)?,
        _ => {
            return Err(Error::file(
                path,
                format!(
                    "unknown point cloud extension {:?} (supported: {})",
                    ext,
                    CLOUD_EXTENSIONS.iter().map(|e| format!(".{e}")).collect::<Vec<_>>().join(", ")
                ),
            ))
        }
    };
    if cloud.points.is_empty() {
        return Err(Error::file(path, "no points (empty point cloud)"));
    }
    Ok(cloud)
}

/// Removes points with a NaN or infinite coordinate (and their intensity);
/// returns how many were dropped. Order of the remaining points is kept.
pub fn drop_non_finite(cloud: &mut Cloud) -> usize {
    let before = cloud.points.len();
    let keep: Vec<bool> = cloud.points.iter().map(|p| p.iter().all(|c| c.is_finite())).collect();
    if keep.iter().all(|&k| k) {
        return 0;
    }
    let mut i = 0;
    cloud.points.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    if let Some(intensity) = cloud.intensity.as_mut() {
        let mut j = 0;
        intensity.retain(|_| {
            j += 1;
            keep[j - 1]
        });
    }
    before - cloud.points.len()
}

/// Fails with a clear message when a header announces more than [`MAX_POINTS`].
pub(crate) fn check_point_count(path: &Path, n: u64) -> Result<usize> {
    if n > MAX_POINTS as u64 {
        return Err(Error::file(path, format!("{n} points is more than the supported maximum of {MAX_POINTS}")));
    }
    Ok(n as usize)
}

/// Reads a whole file, mapping failures to [`Error::Io`] with the path.
pub(crate) fn read_all(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Writes a file atomically: `write` fills a temporary file in the same
/// directory, which is then renamed over `path`. On any failure nothing is
/// left at `path` (an existing file there stays untouched) and the error is
/// one line naming `path`.
pub fn atomic_write<F>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new().prefix(".halflow-tmp-").tempfile_in(dir).map_err(|e| Error::io(path, e))?;
    {
        let mut out = std::io::BufWriter::new(tmp.as_file());
        write(&mut out).map_err(|e| Error::io(path, e))?;
        out.flush().map_err(|e| Error::io(path, e))?;
    }
    // tempfile creates 0600 files; outputs are ordinary user files.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}
