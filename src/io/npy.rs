//! NumPy `.npy`: float32 or float64 arrays `(N, 3)` or `(N, >=3)`.

use std::path::Path;

use npyz::WriterBuilder;

use super::{atomic_write, check_point_count, read_all, Cloud};
use crate::{Error, Result};

pub(crate) fn read(path: &Path) -> Result<Cloud> {
    let bytes = read_all(path)?;
    let bad = |msg: String| Error::file(path, msg);
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(format!("not a .npy file ({e})")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] < 3 {
        return Err(bad(format!("array shape {shape:?}, expected (N, 3) or (N, >=3)")));
    }
    let n = check_point_count(path, shape[0])?;
    let cols = shape[1] as usize;
    let fortran = npy.order() == npyz::Order::Fortran;
    let dtype = npy.dtype();
    let values: Vec<f64> = match dtype.descr().as_str() {
        "'<f4'" | "'>f4'" => npy.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
        "'<f8'" | "'>f8'" => npy.into_vec::<f64>(),
        other => return Err(bad(format!("dtype {other}, expected float32 or float64"))),
    }
    .map_err(|e| bad(format!("bad array data ({e})")))?;
    // Element (i, j) of a C-order array is at i*cols + j, of a Fortran one at j*n + i.
    let at = |i: usize, j: usize| if fortran { values[j * n + i] } else { values[i * cols + j] };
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
