//! `halflow.write_mcap`: a drive's flow for Foxglove, as `halflow flow ...
//! -o flow.mcap` writes it (the library's `scan_pipeline::drive`).

use std::path::PathBuf;

use halflow::recording::foxglove::{parse_serve_address, FlowPublisher};
use halflow::recording::Recording;
use halflow::refine::RefineOptions;
use halflow::scan_pipeline::drive::{drive_flow, Drive, DEFAULT_FRAME_ID};
use halflow::scan_pipeline::{RegionRules, ScanFlowOptions};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{points, poses_array};
use crate::engine::{frame_by_name, warn, PyEngine, PyRegion};
use crate::errors::IntoPy;

/// The scans: a recording (with `topic`, `pair`), a folder, or a sequence of (N, 3) arrays.
fn drive_of(
    source: &Bound<'_, PyAny>,
    topic: Option<&str>,
    pair: Option<(usize, usize)>,
    stamps: Option<Vec<f64>>,
    frame_id: &str,
) -> PyResult<Drive> {
    if let Ok(path) = source.extract::<PathBuf>() {
        let py = source.py();
        if Recording::is_recording(&path) {
            let Some(topic) = topic else {
                let topics = py.detach(|| Recording::open(&path)?.topics()).py_err()?;
                let list = halflow::recording::describe_topics(&topics);
                return Err(PyValueError::new_err(format!("{}: a recording needs topic=; its topics: {list}", path.display())));
            };
            return py
                .detach(|| match pair {
                    Some((i, j)) => Drive::recording_pair(&path, topic, i, j),
                    None => Drive::recording(&path, topic),
                })
                .py_err();
        }
        if topic.is_some() || pair.is_some() {
            return Err(PyValueError::new_err(format!("{}: topic= and pair= are for recordings", path.display())));
        }
        return py.detach(|| Drive::folder(&path)).py_err();
    }
    if topic.is_some() || pair.is_some() {
        return Err(PyValueError::new_err("topic= and pair= are for recordings"));
    }
    let mut scans = Vec::new();
    for (k, scan) in source.try_iter()?.enumerate() {
        scans.push(points(&format!("scans[{k}]"), &scan?)?.rows().to_vec());
    }
    // Arrays are Velodyne-frame unless frame= says otherwise (set by the caller).
    Drive::arrays(scans, stamps.as_deref(), frame_id, halflow::io::Frame::Velodyne).py_err()
}

/// Scene flow of every consecutive pair of a drive, for Foxglove, as
/// `halflow flow SOURCE -o OUTPUT` writes an .mcap: per pair a
/// foxglove.PointCloud of PC1 (float32 x y z flow_x flow_y flow_z, uint8
/// label: 0 static, 1 moving, 2 unknown) at PC1's time in its frame, the
/// sensor's pose as a foxglove.FrameTransform from "odom", and a
/// foxglove.SceneUpdate with an arrow per moving object.
///
/// `source`: a recording (ROS 1 .bag, ROS 2 bag folder or its .db3/.mcap,
/// .mcap; with `topic`, and `pair=(i, j)` for one pair), a folder of scans
/// (sorted by name; times from a times.txt in or beside it, else 10 Hz), or
/// a sequence of (N, 3) arrays (`stamps` in seconds, default 10 Hz from 0;
/// `frame_id`). `frame`: the scans' ("velodyne" or "net"; default: the
/// source's). `serve`: also publish live over the Foxglove WebSocket
/// protocol on "HOST:PORT" while it runs. Returns a dict: pairs, clouds,
/// transforms, scene_updates, and poses ((K, 3, 4) float64: the sensor's pose in odom
/// at each scan, KITTI rows).
///
/// Example::
///
///     >>> halflow.write_mcap(halflow.Engine(), "data/kitti-00", "flow.mcap")["pairs"]
///     3
#[pyfunction]
#[pyo3(signature = (engine, source, output, *, topic=None, pair=None, stamps=None, frame_id=DEFAULT_FRAME_ID,
                    frame=None, region=None, passes=1, seed=0, refine=true, serve=None))]
#[allow(clippy::too_many_arguments)] // the CLI's options, by name
pub fn write_mcap<'py>(
    py: Python<'py>,
    engine: Bound<'py, PyEngine>,
    source: &Bound<'py, PyAny>,
    output: PathBuf,
    topic: Option<String>,
    pair: Option<(usize, usize)>,
    stamps: Option<Vec<f64>>,
    frame_id: &str,
    frame: Option<&str>,
    region: Option<Bound<'py, PyRegion>>,
    passes: usize,
    seed: u64,
    refine: bool,
    serve: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let serve = serve.map(parse_serve_address).transpose().map_err(|e| PyValueError::new_err(format!("serve: {e}")))?;
    let drive = drive_of(source, topic.as_deref(), pair, stamps, frame_id)?;
    let opts = ScanFlowOptions {
        frame: frame.map(frame_by_name).transpose()?.unwrap_or(drive.frame()),
        region: region.map_or(RegionRules::default(), |r| r.get().rules),
        passes,
        seed,
        refine: refine.then(RefineOptions::default),
    };
    let engine = engine.get();
    let (summary, notes) = py
        .detach(|| -> halflow::Result<_> {
            let mut out = FlowPublisher::new(Some(&output), serve.as_ref().map(|(h, p)| (h.as_str(), *p)))?;
            let mut notes = Vec::new();
            let summary = drive_flow(&engine.lock(), drive, &opts, &mut out, &mut |r| {
                for n in r.flow.refined.iter().flat_map(|f| &f.notes) {
                    notes.push(format!("{}: {n}", r.pc1.name.display()));
                }
            })?;
            // The server (if any) stops here: when the call returns.
            drop(out.finish()?);
            Ok((summary, notes))
        })
        .py_err()?;
    for n in notes {
        warn(py, n)?;
    }
    let d = PyDict::new(py);
    d.set_item("pairs", summary.pairs)?;
    d.set_item("clouds", summary.published.clouds)?;
    d.set_item("transforms", summary.published.transforms)?;
    d.set_item("scene_updates", summary.published.scene_updates)?;
    d.set_item("poses", poses_array(py, &summary.poses))?;
    Ok(d)
}
