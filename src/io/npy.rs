//! NumPy `.npy`: float32 or float64 arrays `(N, 3)` or `(N, >=3)`, C or
//! Fortran order, either byte order.

use std::path::Path;

use npyz::WriterBuilder;

use super::{atomic_write, check_point_count, read_all, Cloud};
use crate::{Error, Result};

/// Decodes the header with npyz, then the data straight from the bytes (a
/// per-element iterator is ~6x slower on 10 M points).
pub(crate) fn read(path: &Path) -> Result<Cloud> {
    let bytes = read_all(path)?;
    let bad = |msg: String| Error::file(path, msg);
    let mut data: &[u8] = &bytes;
    let header = npyz::NpyHeader::from_reader(&mut data).map_err(|e| bad(format!("not a .npy file ({e})")))?;
    let shape = header.shape().to_vec();
    if shape.len() != 2 || shape[1] < 3 {
        return Err(bad(format!("array shape {shape:?}, expected (N, 3) or (N, >=3)")));
    }
    let n = check_point_count(path, shape[0])?;
    let cols = shape[1] as usize;
    let decode: fn(&[u8]) -> f64 = match header.dtype().descr().as_str() {
        "'<f4'" => |b| f32::from_le_bytes(b.try_into().unwrap()) as f64,
        "'>f4'" => |b| f32::from_be_bytes(b.try_into().unwrap()) as f64,
        "'<f8'" => |b| f64::from_le_bytes(b.try_into().unwrap()),
        "'>f8'" => |b| f64::from_be_bytes(b.try_into().unwrap()),
        other => return Err(bad(format!("dtype {other}, expected float32 or float64"))),
    };
    let size = if header.dtype().descr().contains('4') { 4 } else { 8 };
    if data.len() < n * cols * size {
        return Err(bad(format!("array data is truncated: {} bytes for shape {shape:?}", data.len())));
    }
    // Element (i, j) of a C-order array is at i*cols + j, of a Fortran one at j*n + i.
    let fortran = header.order() == npyz::Order::Fortran;
    let at = |i: usize, j: usize| {
        let k = if fortran { j * n + i } else { i * cols + j };
        decode(&data[k * size..(k + 1) * size])
    };
    let points = (0..n).map(|i| [at(i, 0) as f32, at(i, 1) as f32, at(i, 2) as f32]).collect();
    let intensity = (cols >= 4).then(|| (0..n).map(|i| at(i, 3) as f32).collect());
    Ok(Cloud { points, intensity })
}

/// Writes an `(N, 3)` float32 C-order `.npy` (e.g. scene flow), atomically.
pub fn write_npy_f32(path: &Path, rows: &[[f32; 3]]) -> Result<()> {
    write_npy_f32_matrix(path, rows.as_flattened(), 3)
}

/// Writes row-major `data` as an `(len / cols, cols)` float32 `.npy`, atomically.
pub fn write_npy_f32_matrix(path: &Path, data: &[f32], cols: usize) -> Result<()> {
    atomic_write(path, |w| {
        let mut writer = npyz::WriteOptions::<f32>::new()
            .default_dtype()
            .shape(&[(data.len() / cols.max(1)) as u64, cols as u64])
            .writer(w)
            .begin_nd()?;
        writer.extend(data.iter().copied())?;
        writer.finish()
    })
}
