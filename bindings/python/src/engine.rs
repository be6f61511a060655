//! `halflow.Engine`, `halflow.Region` and `halflow.FlowResult`.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use halflow::io::Frame;
use halflow::scan_pipeline::{scan_flow, GroundHeight, RegionRules, ScanFlowOptions};
use halflow::{EngineOptions, FlowOptions, Preset, Sampling};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyUserWarning, PyValueError};
use pyo3::prelude::*;

use crate::arrays::{index_array, points, rows_array};
use crate::errors::IntoPy;

/// The HALFlow network on one device. `weights`: a .safetensors file in the
/// halflow format (None: the built-in weights); `preset`: "ft3d" (8192
/// points per cloud), "kitti" (16384) or a point count N (N/4 >= 1024);
/// `adapter`: a substring of the adapter name (default: HALFLOW_ADAPTER,
/// else the best adapter; see halflow.adapters()).
///
/// Build it once and reuse it: calls allocate nothing on the device. It can
/// be shared by threads; their calls run one at a time (a forward pass
/// reuses the engine's device buffers), with the GIL released. For parallel
/// work use one engine per process (per GPU).
///
/// Example::
///
///     >>> import numpy as np, halflow
///     >>> engine = halflow.Engine(preset="ft3d")
///     >>> wall = np.stack(np.meshgrid(np.linspace(-5, 5, 100), np.linspace(0, 3, 90)), -1).reshape(-1, 2)
///     >>> pc1 = np.c_[wall, np.full(len(wall), 10.0)].astype(np.float32)  # network frame: z forward
///     >>> r = engine.flow(pc1, pc1 - [0, 0, 0.5], seed=1)
///     >>> r.points.shape, r.flow.shape
///     ((2048, 3), (2048, 3))
#[pyclass(frozen, name = "Engine", module = "halflow")]
pub struct PyEngine {
    engine: Mutex<halflow::Engine>,
    preset: Preset,
    preset_name: String,
    device: String,
}

impl PyEngine {
    #[allow(clippy::too_many_arguments)] // scan_flow's Python signature
    fn scan<'py>(
        &self,
        py: Python<'py>,
        pc1: &Bound<'py, PyAny>,
        pc2: &Bound<'py, PyAny>,
        frame: &str,
        region: Option<Bound<'py, PyRegion>>,
        passes: usize,
        seed: u64,
        refine: bool,
    ) -> PyResult<halflow::scan_pipeline::ScanFlow> {
        let frame = frame_by_name(frame)?;
        let rules = region.map_or(RegionRules::default(), |r| r.get().rules);
        let (p1, p2) = (points("pc1", pc1)?, points("pc2", pc2)?);
        let (r1, r2) = (p1.rows(), p2.rows());
        let opts = ScanFlowOptions { frame, region: rules, passes, seed, ..Default::default() };
        let opts = if refine { opts } else { opts.network_only() };
        let out = py.detach(|| scan_flow(&self.lock(), r1, r2, &opts)).py_err()?;
        for (name, dropped, total) in [("pc1", out.non_finite[0], r1.len()), ("pc2", out.non_finite[1], r2.len())] {
            if dropped > 0 {
                warn(py, format!("{name}: dropped {dropped} of {total} points with non-finite coordinates"))?;
            }
        }
        for (name, kept) in [("pc1", out.in_region[0]), ("pc2", out.in_region[1])] {
            if kept < self.preset.n {
                let n = self.preset.n;
                warn(py, format!("{name}: {kept} points in the region < {n} network points: the sample repeats points"))?;
            }
        }
        for note in out.refined.iter().flat_map(|r| &r.notes) {
            warn(py, note.clone())?;
        }
        Ok(out)
    }

    /// The engine, for one call (the GIL must not be held while waiting).
    pub fn lock(&self) -> MutexGuard<'_, halflow::Engine> {
        // A panic inside a call cannot leave the engine half-updated (each
        // run rewrites its inputs), so a poisoned lock is still usable.
        self.engine.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Which points of a LiDAR scan the network sees: `halflow flow`'s region
/// options, same names and defaults. In the network frame: depth (forward)
/// in (0, max_depth) unless keep_behind; points lower than ground_height
/// dropped on Velodyne-frame input unless keep_ground (ground_height="auto":
/// 0.38 m above the ground found in pc1, as --ground-height auto; for
/// scan_flow only); horizontal distance at most max_radius. Region.all()
/// keeps every point (--no-region).
///
/// Example::
///
///     >>> halflow.Region(max_depth=50.0, keep_ground=True)
///     Region(max_depth=50.0, keep_behind=False, ground_height=-1.35, keep_ground=True, max_radius=None)
#[pyclass(frozen, name = "Region", module = "halflow")]
#[derive(Clone)]
pub struct PyRegion {
    pub rules: RegionRules,
}

#[pymethods]
impl PyRegion {
    #[new]
    #[pyo3(signature = (*, max_depth=35.0, keep_behind=false, ground_height=None, keep_ground=false, max_radius=None))]
    fn new(
        max_depth: f32,
        keep_behind: bool,
        ground_height: Option<&Bound<'_, PyAny>>,
        keep_ground: bool,
        max_radius: Option<f32>,
    ) -> PyResult<Self> {
        let ground_height = match ground_height {
            None => RegionRules::default().ground_height,
            Some(g) if g.extract::<String>().is_ok_and(|s| s == "auto") => GroundHeight::Auto,
            Some(g) => match g.extract::<f32>() {
                Ok(h) if h.is_finite() => GroundHeight::At(h),
                _ => return Err(PyValueError::new_err(format!("ground_height: expected a height in metres or 'auto', got {g}"))),
            },
        };
        Ok(PyRegion { rules: RegionRules { max_depth, keep_behind, ground_height, keep_ground, max_radius, everything: false } })
    }

    /// Every point (the CLI's `--no-region`).
    #[staticmethod]
    fn all() -> Self {
        PyRegion { rules: RegionRules::EVERYTHING }
    }

    #[getter]
    fn max_depth(&self) -> f32 {
        self.rules.max_depth
    }
    #[getter]
    fn keep_behind(&self) -> bool {
        self.rules.keep_behind
    }
    /// The height in metres, or "auto".
    #[getter]
    fn ground_height<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self.rules.ground_height {
            GroundHeight::At(h) => Ok(h.into_pyobject(py)?.into_any()),
            GroundHeight::Auto => Ok("auto".into_pyobject(py)?.into_any()),
        }
    }
    #[getter]
    fn keep_ground(&self) -> bool {
        self.rules.keep_ground
    }
    #[getter]
    fn max_radius(&self) -> Option<f32> {
        self.rules.max_radius
    }
    #[getter]
    fn everything(&self) -> bool {
        self.rules.everything
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyRegion>().is_ok_and(|o| o.get().rules == self.rules)
    }

    fn __repr__(&self) -> String {
        let r = &self.rules;
        if r.everything {
            return "Region.all()".into();
        }
        let radius = r.max_radius.map_or("None".to_string(), |v| format!("{v:?}"));
        let py_bool = |b: bool| if b { "True" } else { "False" };
        format!(
            "Region(max_depth={:?}, keep_behind={}, ground_height={}, keep_ground={}, max_radius={radius})",
            r.max_depth,
            py_bool(r.keep_behind),
            match r.ground_height {
                GroundHeight::At(h) => format!("{h:?}"),
                GroundHeight::Auto => "'auto'".to_string(),
            },
            py_bool(r.keep_ground)
        )
    }
}

/// An (n, 3) float32 array held by a result.
type Points3 = Py<PyArray2<f32>>;

/// The network's sampled PC1 points and their flow (and coarser levels).
#[pyclass(frozen, name = "FlowResult", module = "halflow")]
pub struct PyFlowResult {
    /// (n0, 3) float32: the sampled PC1 points (input coordinates).
    #[pyo3(get)]
    points: Py<PyArray2<f32>>,
    /// (n0, 3) float32: their scene flow (metres, network frame).
    #[pyo3(get)]
    flow: Py<PyArray2<f32>>,
    /// (n0,) int64: the PC1 row of each point.
    #[pyo3(get)]
    rows: Py<PyArray1<i64>>,
    /// (3,) float32: the centroid subtracted from both clouds.
    #[pyo3(get)]
    center: Py<PyArray1<f32>>,
    /// Levels 1, 2, 3 as (points, flow) pairs when `all_levels=True`, else empty.
    #[pyo3(get)]
    levels: Vec<(Points3, Points3)>,
    count: usize,
}

#[pymethods]
impl PyFlowResult {
    fn __repr__(&self) -> String {
        format!("FlowResult({} points, {} coarser levels)", self.count, self.levels.len())
    }
}

pub(crate) fn frame_by_name(name: &str) -> PyResult<Frame> {
    match name {
        "velodyne" => Ok(Frame::Velodyne),
        "net" => Ok(Frame::Net),
        _ => Err(PyValueError::new_err(format!("frame {name:?}: expected \"velodyne\" or \"net\""))),
    }
}

pub(crate) fn warn(py: Python<'_>, msg: String) -> PyResult<()> {
    let text = std::ffi::CString::new(msg).unwrap_or_default();
    PyErr::warn(py, &py.get_type::<PyUserWarning>(), &text, 1)
}

#[pymethods]
impl PyEngine {
    #[new]
    #[pyo3(signature = (weights=None, preset="ft3d", adapter=None))]
    fn new(py: Python<'_>, weights: Option<PathBuf>, preset: &str, adapter: Option<String>) -> PyResult<Self> {
        let preset_name = preset.to_string();
        let (engine, preset) = py
            .detach(|| -> halflow::Result<_> {
                let preset = Preset::parse(&preset_name)?;
                let w = match &weights {
                    Some(p) => halflow::Weights::load(p)?,
                    None => halflow::default_weights(),
                };
                Ok((halflow::Engine::new(&w, &EngineOptions { preset, adapter, ..Default::default() })?, preset))
            })
            .py_err()?;
        let device = engine.gpu().describe();
        Ok(PyEngine { engine: Mutex::new(engine), preset, preset_name, device })
    }

    /// The adapter in use, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)".
    #[getter]
    fn device(&self) -> &str {
        &self.device
    }
    /// The preset name given ("ft3d", "kitti" or a point count).
    #[getter]
    fn preset(&self) -> &str {
        &self.preset_name
    }
    /// Points the network samples per cloud.
    #[getter]
    fn n(&self) -> usize {
        self.preset.n
    }
    /// Layer-0 points (the points flow is predicted for).
    #[getter]
    fn n0(&self) -> usize {
        self.preset.n0
    }

    fn __repr__(&self) -> String {
        format!("Engine(preset={:?}, device={:?})", self.preset_name, self.device)
    }

    /// Scene flow of pc1 towards pc2, both (N, 3) float32/float64 arrays (any
    /// N; (N, >=3) uses columns 0-2) in the network frame (x left, y up, z
    /// forward). The network samples engine.n points of each cloud with
    /// `seed` (same seed, same result) and returns the engine.n0 sampled
    /// PC1 points with their flow; with as_given=True each cloud must have
    /// exactly engine.n points, used in order. all_levels=True adds the
    /// coarser levels (1024, 256, 64 points) as FlowResult.levels.
    /// C-contiguous (N, 3) float32 input is read in place, without a copy.
    ///
    /// Example::
    ///
    ///     >>> r = engine.flow(pc1, pc2, seed=0, all_levels=True)
    ///     >>> moved = r.points + r.flow          # where the sampled points go
    ///     >>> [p.shape[0] for p, f in r.levels]
    ///     [1024, 256, 64]
    #[pyo3(signature = (pc1, pc2, *, seed=0, as_given=false, all_levels=false))]
    fn flow(
        &self,
        py: Python<'_>,
        pc1: &Bound<'_, PyAny>,
        pc2: &Bound<'_, PyAny>,
        seed: u64,
        as_given: bool,
        all_levels: bool,
    ) -> PyResult<PyFlowResult> {
        let (p1, p2) = (points("pc1", pc1)?, points("pc2", pc2)?);
        let (r1, r2) = (p1.rows(), p2.rows());
        let sampling = if as_given { Sampling::AsGiven } else { Sampling::Random { seed } };
        let r = py.detach(|| self.lock().flow(r1, r2, &FlowOptions { sampling, all_levels })).py_err()?;
        let levels = r.coarse.into_iter().map(|l| (rows_array(py, l.points).unbind(), rows_array(py, l.flow).unbind())).collect();
        Ok(PyFlowResult {
            count: r.pc1_rows.len(),
            rows: index_array(py, &r.pc1_rows).unbind(),
            points: rows_array(py, r.points).unbind(),
            flow: rows_array(py, r.flow).unbind(),
            center: PyArray1::from_slice(py, &r.center).unbind(),
            levels,
        })
    }

    /// Flow for every row of a full LiDAR scan, as `halflow flow PC1 PC2 -o
    /// x.npy` writes it: an (N, 3) float32 array, one row per pc1 row, in
    /// `frame` ("velodyne": KITTI x forward, y left, z up; "net": the network
    /// frame). Rows the network sampled get its flow, other rows inside the
    /// region get flow interpolated from the network's points (3 nearest,
    /// inverse squared distance), rows outside the region (or with a
    /// non-finite coordinate) get NaN. region=None is the CLI's default
    /// (Region()); passes > 1 runs more network passes over disjoint samples.
    ///
    /// Example::
    ///
    ///     >>> pc1 = halflow.read_cloud("data/kitti-00/000000.bin")
    ///     >>> pc2 = halflow.read_cloud("data/kitti-00/000001.bin")
    ///     >>> flow = engine.scan_flow(pc1, pc2, region=halflow.Region(max_depth=30.0), passes=2)
    ///     >>> inside = ~np.isnan(flow[:, 0])   # the rows the region kept
    ///
    /// refine=True (the default, as the CLI's --refine on) refines the
    /// network's flow with the scans' geometry: every finite row gets flow
    /// (the ego-motion for static points, ground and far points included; a
    /// rigid motion per moving object); refine=False gives the network's flow
    /// alone. scan_flow_details returns the labels and motions too.
    #[pyo3(signature = (pc1, pc2, *, frame="velodyne", region=None, passes=1, seed=0, refine=true))]
    #[allow(clippy::too_many_arguments)] // the Python signature
    fn scan_flow<'py>(
        &self,
        py: Python<'py>,
        pc1: &Bound<'py, PyAny>,
        pc2: &Bound<'py, PyAny>,
        frame: &str,
        region: Option<Bound<'py, PyRegion>>,
        passes: usize,
        seed: u64,
        refine: bool,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let out = self.scan(py, pc1, pc2, frame, region, passes, seed, refine)?;
        Ok(rows_array(py, out.flow))
    }

    /// scan_flow's flow with what the refinement found, as a dict: "flow"
    /// ((N, 3) float32), "labels" ((N,) uint8: 0 static, 1 moving, 2
    /// unknown; None with refine=False) and "summary" (the CLI's JSON
    /// sidecar as a dict: "ego_motion" 4x4 taking PC1 to PC2 coordinates,
    /// "objects", "labels" counts, "notes"; None with refine=False).
    ///
    /// Example::
    ///
    ///     >>> out = engine.scan_flow_details(pc1, pc2)
    ///     >>> moving = out["labels"] == 1
    ///     >>> ego = np.array(out["summary"]["ego_motion"])
    #[pyo3(signature = (pc1, pc2, *, frame="velodyne", region=None, passes=1, seed=0, refine=true))]
    #[allow(clippy::too_many_arguments)] // the Python signature
    fn scan_flow_details<'py>(
        &self,
        py: Python<'py>,
        pc1: &Bound<'py, PyAny>,
        pc2: &Bound<'py, PyAny>,
        frame: &str,
        region: Option<Bound<'py, PyRegion>>,
        passes: usize,
        seed: u64,
        refine: bool,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let out = self.scan(py, pc1, pc2, frame, region, passes, seed, refine)?;
        let d = pyo3::types::PyDict::new(py);
        let labels = out.labels.as_ref().map(|l| PyArray1::from_vec(py, l.iter().map(|v| *v as u8).collect()));
        let summary = match &out.refined {
            Some(r) => Some(py.import("json")?.call_method1("loads", (r.summary_json().to_string(),))?),
            None => None,
        };
        d.set_item("flow", rows_array(py, out.flow))?;
        d.set_item("labels", labels)?;
        d.set_item("summary", summary)?;
        Ok(d)
    }

    /// Whether `flow`/`scan_flow` would read this array in place (no copy).
    #[staticmethod]
    #[pyo3(name = "_borrows")]
    fn borrows(array: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(points("array", array)?.is_borrowed())
    }
}
