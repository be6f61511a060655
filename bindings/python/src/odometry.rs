//! `halflow.Odometry`: `halflow odometry` fed one scan at a time.

use std::path::PathBuf;

use halflow::io::Frame;
use halflow::odometry::Rigid;
use halflow::scan_pipeline::{solver_by_name, OdometryOptions, RegionRules, ScanOdometry};
use numpy::{PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::{matrix4, points, pose_array, poses_array};
use crate::engine::{PyEngine, PyRegion};
use crate::errors::IntoPy;

/// LiDAR odometry from scene flow, one scan at a time: the poses equal the
/// lines of `halflow odometry DIR -o poses.txt` with the same options.
/// Each pair runs one network pass and a rigid fit (`solver`: "cauchy",
/// robust to moving objects, or "plain", one SVD as the paper). Scans are
/// in the KITTI Velodyne frame; region=None is the paper's (0 < depth <
/// 35 m, ground removed), Region.all() keeps every point. Poses are in the
/// Velodyne frame, or in the camera-0 frame with `calib` (a KITTI calib.txt
/// path, whose Tr line is used, or a (3, 4)/(4, 4) velodyne-to-camera matrix).
/// refine=True (the default, as the CLI's --refine on) starts a registration
/// of the whole scans from each rigid fit; refine=False keeps the fit alone.
///
/// Example::
///
///     >>> odo = halflow.Odometry(halflow.Engine(), calib="data/kitti-00/calib.txt")
///     >>> for path in sorted(glob.glob("data/kitti-00/*.bin")):
///     ...     pose = odo.push(halflow.read_cloud(path))   # (3, 4)
///     >>> np.savetxt("poses.txt", odo.poses.reshape(-1, 12))
#[pyclass(name = "Odometry", module = "halflow")]
pub struct PyOdometry {
    engine: Py<PyEngine>,
    state: ScanOdometry,
}

/// `calib`: a KITTI calib.txt path (its `Tr` line) or a (3, 4)/(4, 4) matrix.
fn calibration(obj: &Bound<'_, PyAny>) -> PyResult<Rigid> {
    if let Ok(path) = obj.extract::<PathBuf>() {
        let py = obj.py();
        return Ok(Rigid::from_matrix(&py.detach(|| halflow::io::read_calib_tr(&path)).py_err()?));
    }
    Ok(Rigid::from_matrix(&matrix4("calib", obj)?))
}

#[pymethods]
impl PyOdometry {
    #[new]
    #[pyo3(signature = (engine, *, solver="cauchy", region=None, calib=None, seed=0, refine=true))]
    fn new(
        engine: Py<PyEngine>,
        solver: &str,
        region: Option<Bound<'_, PyRegion>>,
        calib: Option<&Bound<'_, PyAny>>,
        seed: u64,
        refine: bool,
    ) -> PyResult<Self> {
        let solver = solver_by_name(solver).py_err()?;
        // Scans are Velodyne-frame: the default region is the CLI's (ground removed).
        let rules = region.map_or(RegionRules::default(), |r| r.get().rules);
        let region = rules.fixed_region(Frame::Velodyne).ok_or_else(|| {
            PyValueError::new_err("region: ground_height='auto' is for scan_flow; odometry takes a height in metres")
        })?;
        let calib_tr = calib.map(calibration).transpose()?;
        Ok(PyOdometry {
            engine,
            state: ScanOdometry::new(OdometryOptions { solver, region, seed, calib_tr, refine: refine.then(Default::default) }),
        })
    }

    /// Takes the next scan, (N, 3) or (N, >=3) in the KITTI Velodyne frame,
    /// and returns its (3, 4) pose; the first scan's is the identity.
    fn push<'py>(&mut self, py: Python<'py>, scan: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let scan = points("scan", scan)?;
        let rows = scan.rows();
        let (engine, state) = (self.engine.get(), &mut self.state);
        let pose = py.detach(|| state.push(&engine.lock(), rows)).py_err()?;
        Ok(pose_array(py, &pose))
    }

    /// (K, 3, 4) float64: every pose so far, as the lines of the CLI's pose file.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        poses_array(py, &self.state.poses())
    }

    #[getter]
    fn engine(&self, py: Python<'_>) -> Py<PyEngine> {
        self.engine.clone_ref(py)
    }

    fn __len__(&self) -> usize {
        self.state.len()
    }

    fn __repr__(&self) -> String {
        format!("Odometry({} scans)", self.state.len())
    }
}
