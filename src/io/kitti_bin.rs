//! KITTI Velodyne `.bin`: float32 little-endian x, y, z, reflectance per point,
//! no header.

use std::path::Path;

use super::atomic_write;
use super::cloud::{Coords, RawCloud};
use super::limits::{check_point_count, MAX_POINTS};
use crate::{Error, Result};

const RECORD_BYTES: u64 = 16;

/// A `.bin` has no magic bytes: its size is what is checked before it is
/// read (a multiple of 16 bytes, at most [`MAX_POINTS`] records).
pub(crate) fn check_head(_head: &[u8], size: u64) -> std::result::Result<(), String> {
    check_size(size)
}

fn check_size(size: u64) -> std::result::Result<(), String> {
    if !size.is_multiple_of(RECORD_BYTES) {
        return Err(format!("size {size} is not a multiple of {RECORD_BYTES} bytes"));
    }
    if size / RECORD_BYTES > MAX_POINTS as u64 {
        return Err(format!("{} points is more than the supported maximum of {MAX_POINTS}", size / RECORD_BYTES));
    }
    Ok(())
}

/// Decodes whole `[f32; 4]` records (no per-point allocation).
pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    check_size(bytes.len() as u64).map_err(|m| Error::file(path, m))?;
    let n = check_point_count(path, bytes.len() as u64 / RECORD_BYTES)?;
    let mut points = Vec::with_capacity(n);
    let mut intensity = Vec::with_capacity(n);
    for r in bytes.chunks_exact(RECORD_BYTES as usize) {
        let v = |k: usize| f32::from_le_bytes([r[4 * k], r[4 * k + 1], r[4 * k + 2], r[4 * k + 3]]);
        points.push([v(0), v(1), v(2)]);
        intensity.push(v(3));
    }
    Ok(RawCloud { coords: Coords::F32(points), intensity: Some(intensity), notices: vec![] })
}

/// Writes raw float32 little-endian values (e.g. flow `(N, 3)` flattened, or
/// KITTI `x, y, z, r` records), atomically.
pub fn write_bin_f32(path: &Path, values: &[f32]) -> Result<()> {
    atomic_write(path, |w| {
        if cfg!(target_endian = "little") {
            w.write_all(bytemuck::cast_slice(values))
        } else {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            w.write_all(&bytes)
        }
    })
}

/// Raw float32 little-endian `(N, 3)` rows (the simulator's `flow/%06d.bin`).
pub fn read_raw_xyz(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = super::limits::read_checked(path, |_, size| match size % 12 {
        0 if size / 12 <= MAX_POINTS as u64 => Ok(()),
        0 => Err(format!("{} rows is more than the supported maximum of {MAX_POINTS}", size / 12)),
        _ => Err(format!("size {size} is not a multiple of 12 bytes")),
    })?;
    if bytes.len() % 12 != 0 {
        return Err(Error::file(path, format!("size {} is not a multiple of 12 bytes", bytes.len())));
    }
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    Ok(bytes.chunks_exact(12).map(|c| [f(&c[0..4]), f(&c[4..8]), f(&c[8..12])]).collect())
}
