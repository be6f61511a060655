//! The native module `halflow._halflow`, re-exported by the `halflow`
//! package: numpy in and out over the library facade, no logic of its own
//! (DESIGN.md, "python binding"). Docs and examples: `halflow/_halflow.pyi`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

mod arrays;
mod engine;
mod errors;
mod foxglove;
mod odometry;

use errors::IntoPy;

/// A point cloud file (.bin KITTI Velodyne, .npy (N, >=3), .ply, .pcd) as an
/// (N, 3) float32 array in the file's frame, rows in file order
/// (non-finite rows kept); with intensity=True a pair (points, intensity),
/// intensity None when the file has none.
///
/// Example::
///
///     >>> pts, refl = halflow.read_cloud("data/kitti-00/000000.bin", intensity=True)
#[pyfunction]
#[pyo3(signature = (path, *, intensity=false))]
fn read_cloud(py: Python<'_>, path: PathBuf, intensity: bool) -> PyResult<Py<PyAny>> {
    let cloud = py.detach(|| halflow::io::read_cloud(&path)).py_err()?;
    let points = arrays::rows_array(py, cloud.points);
    if !intensity {
        return Ok(points.into_any().unbind());
    }
    let values = cloud.intensity.map(|v| PyArray1::from_vec(py, v));
    Ok((points, values).into_pyobject(py)?.into_any().unbind())
}

/// Converts the authors' TensorFlow checkpoint (a prefix `model.ckpt`, its
/// `.index`, or a TF-named .safetensors) to the halflow weights format,
/// written atomically, as `halflow convert CKPT -o OUT --meta K=V`.
///
/// Example::
///
///     >>> halflow.convert("pretrained_model/bestmodel.ckpt", "halflow.safetensors", meta={"preset": "kitti"})
///     >>> engine = halflow.Engine("halflow.safetensors")
#[pyfunction]
#[pyo3(signature = (ckpt, out, *, meta=None))]
fn convert(py: Python<'_>, ckpt: PathBuf, out: PathBuf, meta: Option<BTreeMap<String, String>>) -> PyResult<()> {
    py.detach(|| -> halflow::Result<()> {
        let mut weights = halflow::weights::convert_checkpoint(&ckpt)?;
        weights.metadata.extend(meta.unwrap_or_default());
        weights.save(&out, &weights.metadata)
    })
    .py_err()
}

/// The GPU (and CPU Vulkan) adapters, in the order the engine prefers them:
/// dicts with name, backend, device_type, driver (as `halflow info`).
///
/// Example::
///
///     >>> [a["name"] for a in halflow.adapters()]
///     ['llvmpipe (LLVM 15.0.6, 256 bits)']
#[pyfunction]
fn adapters(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    let list = py.detach(halflow::gpu::list_adapters);
    list.into_iter()
        .map(|a| {
            let d = PyDict::new(py);
            d.set_item("name", a.name)?;
            d.set_item("backend", a.backend)?;
            d.set_item("device_type", a.device_type)?;
            d.set_item("driver", a.driver)?;
            Ok(d)
        })
        .collect()
}

#[pymodule]
fn _halflow(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<engine::PyEngine>()?;
    m.add_class::<engine::PyRegion>()?;
    m.add_class::<engine::PyFlowResult>()?;
    m.add_class::<odometry::PyOdometry>()?;
    m.add_function(wrap_pyfunction!(read_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(convert, m)?)?;
    m.add_function(wrap_pyfunction!(adapters, m)?)?;
    m.add_function(wrap_pyfunction!(foxglove::write_mcap, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
