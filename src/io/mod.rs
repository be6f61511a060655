//! Point cloud, pose and calibration formats (pure Rust, no GPU).
//!
//! Readers: [`read_cloud`] dispatches on the extension through the format
//! table in [`registry`] (`.bin` KITTI Velodyne, `.npy`, `.npz`, `.ply`,
//! `.pcd`, `.las`, `.laz`); [`read_pair_local`] reads two clouds at full
//! precision and moves large (georeferenced) coordinates to a common local
//! origin before they become float32; [`read_poses`], [`read_calib_tr`],
//! [`read_calib_matrix`] read KITTI text files.
//! Writers ([`write_npy_f32`], [`write_bin_f32`], [`write_ply`],
//! [`write_poses`]) all go through [`atomic_write`], so a failed write never
//! leaves a partial file behind.
//!
//! Every reader is total: caps in [`limits`], checked sizes, one-line errors
//! naming the file ([`parse_cloud`] is the from-bytes entry the fuzz targets use).

use std::io::Write;
use std::path::Path;

use crate::{Error, Result};

mod cloud;
mod frame;
mod kitti_bin;
mod las;
pub mod limits;
mod local;
mod npy;
mod npy_header;
mod npz;
mod pcd;
mod ply;
pub mod poses;
pub mod registry;
mod scalar;

pub use cloud::{Cloud, Cloud64};
pub use frame::{net_to_velo, velo_to_net, Frame};
pub use kitti_bin::{read_raw_xyz, write_bin_f32};
pub use limits::{MAX_COORDINATE, MAX_POINTS};
pub use local::{read_pair_local, LocalPair, LOCAL_ORIGIN_BEYOND};
pub use npy::{write_npy_f32, write_npy_f32_matrix};
pub use npz::Npz;
pub use ply::{write_ply, PlyLayer};
pub use poses::{
    find_calib_matrix, parse_calib_matrix, parse_calib_tr, parse_poses, read_calib_matrix, read_calib_text, read_calib_tr,
    read_poses, write_poses, Pose,
};
pub use registry::{default_frame, format_of, input_format, output_format, Format, FORMATS};

/// Extensions [`read_cloud`] understands (listed in its error message).
pub const CLOUD_EXTENSIONS: &[&str] = &["bin", "npy", "npz", "ply", "pcd", "las", "laz"];

/// Reads a point cloud, choosing the format by extension (case-insensitive):
/// - `.bin`: KITTI Velodyne, float32 little-endian x, y, z, reflectance;
/// - `.npy`: float32/float64 `(N, >=3)`; columns 0..3 are x, y, z and, when
///   there are 4 or more columns, column 3 is the intensity; `.npz`: the
///   first array named points, pos1, points1, pc1 or xyz;
/// - `.ply`: ascii, binary_little_endian or binary_big_endian, `vertex`
///   element with x, y, z (other elements skipped with a notice on stderr);
/// - `.pcd`: ascii, binary or binary_compressed, fields x y z (any case);
/// - `.las` / `.laz`: scaled coordinates, point formats 0-10.
///
/// Float64 sources are rounded to float32 here: use [`read_cloud_f64`] or
/// [`read_pair_local`] to keep georeferenced coordinates exact.
///
/// Errors: a missing file is [`Error::Io`] with the path; a file with zero
/// points, a malformed header, more than [`MAX_POINTS`] points or a
/// coordinate beyond [`MAX_COORDINATE`] is [`Error::File`]. Non-finite
/// coordinates are kept: see [`drop_non_finite`].
pub fn read_cloud(path: &Path) -> Result<Cloud> {
    Ok(read_raw(path)?.into_cloud([0.0; 3]))
}

/// [`read_cloud`] in float64 (float32 sources are widened exactly).
pub fn read_cloud_f64(path: &Path) -> Result<Cloud64> {
    Ok(read_raw(path)?.into_cloud64())
}

/// Parses a cloud held in memory, as [`read_cloud`] would read a file with
/// extension `ext` (no notices printed); `name` names it in errors.
pub fn parse_cloud(bytes: &[u8], ext: &str, name: &Path) -> Result<Cloud> {
    let format = registry::format_by_ext(&ext.to_ascii_lowercase())
        .ok_or_else(|| Error::file(name, format!("unknown point cloud extension {ext:?}")))?;
    (format.check_head)(bytes, bytes.len() as u64).map_err(|m| Error::file(name, m))?;
    Ok(checked(name, (format.parse)(bytes, name)?)?.into_cloud([0.0; 3]))
}

/// A file's coordinates at their own precision, checked; notices on stderr.
pub(crate) fn read_raw(path: &Path) -> Result<cloud::RawCloud> {
    let format = input_format(path)?;
    let bytes = limits::read_checked(path, format.check_head)?;
    let raw = checked(path, (format.parse)(&bytes, path)?)?;
    for notice in &raw.notices {
        eprintln!("note: {}: {notice}", path.display());
    }
    Ok(raw)
}

fn checked(path: &Path, raw: cloud::RawCloud) -> Result<cloud::RawCloud> {
    if raw.len() == 0 {
        return Err(Error::file(path, "no points (empty point cloud)"));
    }
    raw.check_magnitude(path)?;
    Ok(raw)
}

/// The rows whose three coordinates are finite, in order; `None` when every
/// row is (the common case: no index list is built).
pub fn finite_rows(points: &[[f32; 3]]) -> Option<Vec<usize>> {
    let finite = |p: &[f32; 3]| p.iter().all(|v| v.is_finite());
    if points.iter().all(finite) {
        return None;
    }
    Some((0..points.len()).filter(|&i| finite(&points[i])).collect())
}

/// Removes points with a NaN or infinite coordinate (and their intensity);
/// returns how many were dropped. Order of the remaining points is kept.
pub fn drop_non_finite(cloud: &mut Cloud) -> usize {
    let Some(rows) = finite_rows(&cloud.points) else {
        return 0;
    };
    let before = cloud.points.len();
    cloud.points = rows.iter().map(|&i| cloud.points[i]).collect();
    if let Some(intensity) = cloud.intensity.as_mut() {
        *intensity = rows.iter().map(|&i| intensity[i]).collect();
    }
    before - cloud.points.len()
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
