//! numpy in and out: point arrays borrowed without a copy where their layout
//! allows, checked shapes and dtypes, results handed to numpy without a copy.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// An `(N, 3)` cloud from Python: borrowed when it is C-contiguous float32
/// with exactly 3 columns, else converted (float64 → float32 as the `.npy`
/// reader does, extra columns dropped).
pub enum Points<'py> {
    Borrowed(PyReadonlyArray2<'py, f32>),
    Owned(Vec<[f32; 3]>),
}

impl Points<'_> {
    pub fn rows(&self) -> &[[f32; 3]] {
        match self {
            // Checked contiguous with 3 columns when borrowed.
            Points::Borrowed(a) => bytemuck::cast_slice(a.as_slice().expect("checked C-contiguous")),
            Points::Owned(v) => v,
        }
    }

    /// True when no copy was made (tests check the borrow happens).
    pub fn is_borrowed(&self) -> bool {
        matches!(self, Points::Borrowed(_))
    }
}

fn describe(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "object".into())
}

/// `obj` as points, or a ValueError naming `name` and what is wrong.
pub fn points<'py>(name: &str, obj: &Bound<'py, PyAny>) -> PyResult<Points<'py>> {
    let Ok(array) = obj.cast::<PyUntypedArray>() else {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a numpy array of shape (N, 3), got {} (use numpy.asarray)",
            describe(obj)
        )));
    };
    let shape = array.shape().to_vec();
    if shape.len() != 2 || shape[1] < 3 {
        let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, 3) (or (N, >=3): columns 0-2 are x, y, z), got ({})",
            if dims.len() == 1 { format!("{},", dims[0]) } else { dims.join(", ") }
        )));
    }
    let dtype = array.dtype();
    let misaligned = || PyValueError::new_err(format!("{name}: the array's data is not aligned (pass numpy.array(...), a copy)"));
    if let Ok(a) = obj.cast::<PyArray2<f32>>() {
        if !a.data().is_aligned() {
            return Err(misaligned());
        }
        let view = a.try_readonly().map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
        if shape[1] == 3 && view.is_c_contiguous() {
            return Ok(Points::Borrowed(view));
        }
        let a = view.as_array();
        return Ok(Points::Owned(a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect()));
    }
    if let Ok(a) = obj.cast::<PyArray2<f64>>() {
        if !a.data().is_aligned() {
            return Err(misaligned());
        }
        let view = a.try_readonly().map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
        let a = view.as_array();
        return Ok(Points::Owned(a.rows().into_iter().map(|r| [r[0] as f32, r[1] as f32, r[2] as f32]).collect()));
    }
    let kind = dtype.str().map(|s| s.to_string()).unwrap_or_else(|_| "unknown".into());
    Err(PyValueError::new_err(format!("{name}: expected float32 or float64 coordinates, got dtype {kind}")))
}

/// Rows of 3 as an `(N, 3)` float32 array (the vector moves into numpy).
pub fn rows_array<'py>(py: Python<'py>, rows: Vec<[f32; 3]>) -> Bound<'py, PyArray2<f32>> {
    let n = rows.len();
    let flat = Array2::from_shape_vec((n, 3), rows.into_flattened()).expect("n rows of 3");
    PyArray2::from_owned_array(py, flat)
}

pub fn index_array<'py>(py: Python<'py>, rows: &[usize]) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_owned_array(py, Array1::from_iter(rows.iter().map(|&r| r as i64)))
}

/// Poses as a `(K, 3, 4)` float64 array: KITTI rows (3x4 of the 4x4 matrix).
pub fn poses_array<'py>(py: Python<'py>, poses: &[halflow::odometry::Rigid]) -> Bound<'py, PyArray3<f64>> {
    let flat: Vec<f64> = poses.iter().flat_map(|p| p.to_kitti_row()).collect();
    PyArray3::from_owned_array(py, Array3::from_shape_vec((poses.len(), 3, 4), flat).expect("12 numbers a pose"))
}

pub fn pose_array<'py>(py: Python<'py>, pose: &halflow::odometry::Rigid) -> Bound<'py, PyArray2<f64>> {
    PyArray2::from_owned_array(py, Array2::from_shape_vec((3, 4), pose.to_kitti_row().to_vec()).expect("12 numbers"))
}

/// A `(3, 4)` or `(4, 4)` float matrix (a rigid transform) from Python.
pub fn matrix4(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<[[f64; 4]; 4]> {
    let bad = || PyValueError::new_err(format!("{name}: expected a (3, 4) or (4, 4) float64 matrix or a calib.txt path"));
    let a = obj.cast::<PyArray2<f64>>().map_err(|_| bad())?;
    let view = a.try_readonly().map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
    let v = view.as_array();
    if v.ncols() != 4 || !(v.nrows() == 3 || v.nrows() == 4) {
        return Err(bad());
    }
    let mut m = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    for (r, row) in v.rows().into_iter().enumerate().take(3) {
        for (c, x) in row.iter().enumerate() {
            m[r][c] = *x;
        }
    }
    Ok(m)
}
