//! KITTI Velodyne `.bin`: float32 little-endian x, y, z, reflectance per point,
//! no header.

use std::io::Read;
use std::path::Path;

use super::{atomic_write, check_point_count, Cloud};
use crate::{Error, Result};

const RECORD_BYTES: u64 = 16;

/// Reads the whole file in one `read_exact` straight into `[f32; 4]` records
/// (no per-point allocation: a 10 M point scan is one 160 MB read).
pub(crate) fn read(path: &Path) -> Result<Cloud> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    if size % RECORD_BYTES != 0 {
        return Err(Error::file(path, format!("size {size} is not a multiple of {RECORD_BYTES} bytes")));
    }
    let n = check_point_count(path, size / RECORD_BYTES)?;
    let mut records = vec![[0f32; 4]; n];
    file.read_exact(bytemuck::cast_slice_mut(&mut records)).map_err(|e| Error::io(path, e))?;
    if cfg!(target_endian = "big") {
        for v in records.iter_mut().flatten() {
            *v = f32::from_bits(u32::from_le(v.to_bits()));
        }
    }
    let points = records.iter().map(|r| [r[0], r[1], r[2]]).collect();
    let intensity = records.iter().map(|r| r[3]).collect();
    Ok(Cloud { points, intensity: Some(intensity) })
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
