//! NumPy `.npy`: float32 or float64 arrays `(N, 3)` or `(N, >=3)`, C or
//! Fortran order, either byte order. Header parsed by [`super::npy_header`];
//! writing through `npyz`.

use std::path::Path;

use npyz::WriterBuilder;

use super::atomic_write;
use super::cloud::{Coords, RawCloud};
use super::limits::{check_point_count, mul, MAX_FIELDS};
use super::npy_header::{parse_header, Dtype, NpyHeader};
use super::scalar::Scalar;
use crate::{Error, Result};

/// A parsed array: its header and its data bytes (at least as many as the
/// shape needs: checked by [`split`]).
pub(crate) struct NpyArray<'a> {
    pub header: NpyHeader,
    pub data: &'a [u8],
}

/// Header and data of an `.npy` held in `bytes`; the data length is checked
/// against the shape (with checked arithmetic) before anything is decoded.
pub(crate) fn split(bytes: &[u8]) -> std::result::Result<NpyArray<'_>, String> {
    let header = parse_header(bytes)?;
    let data = &bytes[header.data_start.min(bytes.len())..];
    let need = data_bytes(&header)?;
    if (data.len() as u64) < need {
        return Err(format!("array data is truncated: {} bytes for shape {:?} of {}", data.len(), header.shape, header.descr));
    }
    Ok(NpyArray { header, data })
}

/// Bytes the shape needs: the product of the dimensions times the item size,
/// refused when it overflows.
pub(crate) fn data_bytes(header: &NpyHeader) -> std::result::Result<u64, String> {
    let mut n = header.item_size() as u64;
    for &d in &header.shape {
        n = mul(n, d, &format!("npy shape {:?}", header.shape))?;
    }
    Ok(n)
}

/// Reads an `.npy` point array from `bytes`.
pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let array = split(bytes).map_err(|m| Error::file(path, m))?;
    array.points(path)
}

/// Rows, columns and element type of a point array `(N, >=3)` of float32 or
/// float64, from its header alone (so an `.npz` member is refused before it
/// is inflated).
pub(crate) fn points_layout(h: &NpyHeader, path: &Path) -> Result<(usize, usize, Scalar)> {
    let bad = |msg: String| Error::file(path, msg);
    if h.shape.len() != 2 || h.shape[1] < 3 {
        return Err(bad(format!("array shape {:?}, expected (N, 3) or (N, >=3)", h.shape)));
    }
    if h.shape[1] > MAX_FIELDS as u64 {
        return Err(bad(format!("array has {} columns, more than the {MAX_FIELDS} supported", h.shape[1])));
    }
    let n = check_point_count(path, h.shape[0])?;
    match h.dtype {
        Dtype::Number(t @ (Scalar::F32 | Scalar::F64)) => Ok((n, h.shape[1] as usize, t)),
        _ => Err(bad(format!("dtype '{}', expected float32 or float64", h.descr))),
    }
}

/// How many flags a flag array holds (every element is one), from its header.
pub(crate) fn flags_count(h: &NpyHeader, path: &Path) -> Result<usize> {
    let count = h.shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d)).unwrap_or(u64::MAX);
    check_point_count(path, count)
}

impl NpyArray<'_> {
    /// Rows of an `(N, >=3)` float array: columns 0..3 are x, y, z and column
    /// 3, when there is one, the intensity. float64 stays float64.
    pub fn points(&self, path: &Path) -> Result<RawCloud> {
        let h = &self.header;
        let (n, cols, ty) = points_layout(h, path)?;
        let (size, big) = (ty.size(), h.big_endian);
        // Element (i, j) of a C-order array is at i*cols + j, of a Fortran one at j*n + i
        // (in range: `split` checked n*cols*size <= data.len()).
        let at = |i: usize, j: usize| {
            let k = if h.fortran { j * n + i } else { i * cols + j };
            ty.read(&self.data[k * size..(k + 1) * size], big)
        };
        let coords = if ty == Scalar::F32 {
            Coords::F32((0..n).map(|i| [at(i, 0) as f32, at(i, 1) as f32, at(i, 2) as f32]).collect())
        } else {
            Coords::F64((0..n).map(|i| [at(i, 0), at(i, 1), at(i, 2)]).collect())
        };
        let intensity = (cols >= 4).then(|| (0..n).map(|i| at(i, 3) as f32).collect());
        Ok(RawCloud { coords, intensity, notices: vec![] })
    }

    /// Every element as a flag (bool, or a number != 0), in storage order.
    pub fn flags(&self, path: &Path) -> Result<Vec<bool>> {
        let h = &self.header;
        let n = flags_count(h, path)?;
        let size = h.item_size();
        Ok(match h.dtype {
            Dtype::Bool => self.data[..n].iter().map(|&b| b != 0).collect(),
            Dtype::Number(t) => self.data[..n * size].chunks_exact(size).map(|b| t.read(b, h.big_endian) != 0.0).collect(),
        })
    }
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
