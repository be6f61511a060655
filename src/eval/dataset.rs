//! Finding and loading scene-flow pairs with ground truth.
//!
//! Layouts (see [`discover_pairs`]):
//! - HPLFlowNet processed FlyingThings3D / KITTI: `<dir>/**/<pair>/pc1.npy`, `pc2.npy`,
//!   rows corresponding, flow = pc2 − pc1, network frame.
//! - FlowNet3D `.npz`: `pos1`/`points1`, `pos2`/`points2`, `gt`/`flow`, optional
//!   `valid_mask1`; taken as already in the network frame.
//! - `halflow simulate`: `velodyne/%06d.bin` with `flow/%06d.npy` (or `flow/%06d.bin`,
//!   float32 N×3): pair (k, k+1), flow for every point of k, Velodyne frame.
//! - KITTI odometry: `<dir>/%06d.bin` with `poses.txt` and `calib.txt` (no `flow/`):
//!   pair (k, k+1), ground truth the ego-motion (see [`super::ego_motion`]).

use super::ego_motion;
use crate::odometry::Rigid;
use crate::{Error, Result};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

pub use crate::io::Frame;

/// One evaluation pair: PC1, PC2 and the ground-truth flow of every PC1 point.
#[derive(Clone, Debug, PartialEq)]
pub struct PairData {
    /// The pair's name in reports (its folder or file stem).
    pub name: String,
    /// The first cloud (in `frame`).
    pub pc1: Vec<[f32; 3]>,
    /// The second cloud (in `frame`).
    pub pc2: Vec<[f32; 3]>,
    /// Ground-truth flow, one row per PC1 point.
    pub flow: Vec<[f32; 3]>,
    /// Per-PC1-point validity (FlowNet3D's `valid_mask1`), if the file had one.
    pub valid: Option<Vec<bool>>,
    /// Whether PC2 row i is the partner of PC1 row i (HPLFlowNet layout).
    pub pc2_corresponds: bool,
    /// Frame of `pc1`, `pc2` and `flow`.
    pub frame: Frame,
}

impl PairData {
    /// The pair in the network frame: Velodyne (x, y, z) → (y, z, x), a rotation.
    pub fn to_network_frame(mut self) -> PairData {
        let from = self.frame;
        for v in [&mut self.pc1, &mut self.pc2, &mut self.flow] {
            from.convert_all(Frame::Net, v);
        }
        self.frame = Frame::Net;
        self
    }
}

/// What a layout's ground truth describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GroundTruth {
    /// The flow of every point, moving objects included.
    SceneFlow,
    /// The sensor's ego-motion only: right for static points, wrong on moving objects.
    EgoMotion,
}

/// Where one pair's files are.
#[derive(Clone, Debug, PartialEq)]
pub enum PairSource {
    /// HPLFlowNet processed data: `pc1.npy`, `pc2.npy` with corresponding rows (network frame).
    Hpl {
        /// The pair's name.
        name: String,
        /// `pc1.npy`.
        pc1: PathBuf,
        /// `pc2.npy`.
        pc2: PathBuf,
    },
    /// A FlowNet3D `.npz` with both clouds and the flow (network frame).
    Npz {
        /// The pair's name.
        name: String,
        /// The `.npz` file.
        path: PathBuf,
    },
    /// Two `halflow simulate` scans and the flow of scan 1 (Velodyne frame).
    Simulated {
        /// The pair's name.
        name: String,
        /// Scan k (`.bin`).
        scan1: PathBuf,
        /// Scan k + 1 (`.bin`).
        scan2: PathBuf,
        /// The flow of every point of scan k (`.npy`, or raw float32 N×3).
        flow: PathBuf,
    },
    /// KITTI odometry scans; `motion` takes a static point of scan 1 to scan 2's
    /// coordinates (Velodyne frame).
    Odometry {
        /// The pair's name.
        name: String,
        /// Scan k (`.bin`).
        scan1: PathBuf,
        /// Scan k + 1 (`.bin`).
        scan2: PathBuf,
        /// Scan 1 → scan 2 coordinates of a static point (from `poses.txt` and `calib.txt`).
        motion: Rigid,
    },
}

impl PairSource {
    /// The pair's name in reports.
    pub fn name(&self) -> &str {
        match self {
            PairSource::Hpl { name, .. }
            | PairSource::Npz { name, .. }
            | PairSource::Simulated { name, .. }
            | PairSource::Odometry { name, .. } => name,
        }
    }

    /// What the source's ground truth describes (ego-motion for odometry scans).
    pub fn ground_truth(&self) -> GroundTruth {
        match self {
            PairSource::Odometry { .. } => GroundTruth::EgoMotion,
            _ => GroundTruth::SceneFlow,
        }
    }

    /// Read the pair's files (in their own frame; see [`PairData::to_network_frame`]).
    pub fn load(&self) -> Result<PairData> {
        match self {
            PairSource::Hpl { name, pc1, pc2 } => {
                let (a, b) = (read_npy_points(pc1)?, read_npy_points(pc2)?);
                if a.len() != b.len() {
                    return Err(Error::file(pc2, format!("{} rows but pc1.npy has {}", b.len(), a.len())));
                }
                let flow = a.iter().zip(&b).map(|(p, q)| [q[0] - p[0], q[1] - p[1], q[2] - p[2]]).collect();
                Ok(PairData { name: name.clone(), pc1: a, pc2: b, flow, valid: None, pc2_corresponds: true, frame: Frame::Net })
            }
            PairSource::Npz { name, path } => load_npz(name, path),
            PairSource::Simulated { name, scan1, scan2, flow } => {
                let pc1 = read_bin_points(scan1)?;
                let pc2 = read_bin_points(scan2)?;
                let f = if flow.extension().is_some_and(|e| e == "npy") { read_npy_points(flow)? } else { read_raw_xyz(flow)? };
                if f.len() != pc1.len() {
                    return Err(Error::file(
                        flow,
                        format!("{} flow rows but {} has {} points", f.len(), scan1.display(), pc1.len()),
                    ));
                }
                Ok(PairData {
                    name: name.clone(),
                    pc1,
                    pc2,
                    flow: f,
                    valid: None,
                    pc2_corresponds: false,
                    frame: Frame::Velodyne,
                })
            }
            PairSource::Odometry { name, scan1, scan2, motion } => {
                let finite = |p: &Path| -> Result<Vec<[f32; 3]>> {
                    let mut cloud = crate::io::read_cloud(p)?;
                    crate::io::drop_non_finite(&mut cloud);
                    Ok(cloud.points)
                };
                let (pc1, pc2) = (finite(scan1)?, finite(scan2)?);
                let flow = ego_motion::rigid_flow(&pc1, motion);
                Ok(PairData { name: name.clone(), pc1, pc2, flow, valid: None, pc2_corresponds: false, frame: Frame::Velodyne })
            }
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

/// Points of an `.npy` file of shape (N, ≥3), float32 or float64 (via [`crate::io::read_cloud`]).
pub fn read_npy_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    Ok(crate::io::read_cloud(path)?.points)
}

/// KITTI Velodyne `.bin` (float32 LE x, y, z, reflectance): the xyz of each point.
pub fn read_bin_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    Ok(crate::io::read_cloud(path)?.points)
}

/// Raw float32 LE N×3 (the simulator's `flow/%06d.bin`), via [`crate::io::read_raw_xyz`].
pub fn read_raw_xyz(path: &Path) -> Result<Vec<[f32; 3]>> {
    crate::io::read_raw_xyz(path)
}

/// FlowNet3D `.npz` through [`crate::io::Npz`] (inflated sizes bounded; float64 kept until here).
fn load_npz(name: &str, path: &Path) -> Result<PairData> {
    let mut npz = crate::io::Npz::open(path)?;
    let mut points = |names: &[&str]| -> Result<Vec<[f32; 3]>> {
        match npz.points(names)? {
            Some(c) => Ok(c.points.iter().map(|p| p.map(|v| v as f32)).collect()),
            None => Err(Error::file(path, format!("no array named {}", names.join(" or ")))),
        }
    };
    let pc1 = points(&["pos1", "points1"])?;
    let pc2 = points(&["pos2", "points2"])?;
    let flow = points(&["gt", "flow"])?;
    if flow.len() != pc1.len() {
        return Err(Error::file(path, format!("{} flow rows for {} points", flow.len(), pc1.len())));
    }
    let valid = npz.flags("valid_mask1")?;
    if let Some(v) = &valid {
        if v.len() != pc1.len() {
            return Err(Error::file(path, format!("valid_mask1 has {} entries for {} points", v.len(), pc1.len())));
        }
    }
    Ok(PairData { name: name.to_string(), pc1, pc2, flow, valid, pc2_corresponds: false, frame: Frame::Net })
}

pub(super) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .map_err(io_err(dir))?;
    v.sort();
    Ok(v)
}

/// Deepest folder the pair search descends to below the dataset root.
const MAX_SEARCH_DEPTH: usize = 32;

/// Pair folders below `dir`, depth first in name order. Symlinked folders are
/// followed, but each real folder (its canonical path) is searched once: a link
/// loop or a lattice of links to one folder cannot make the search endless or
/// exponential (walkdir's loop check sees ancestors only, so not the lattice).
fn find_hpl(dir: &Path, root: &Path, depth: usize, seen: &mut HashSet<PathBuf>, out: &mut Vec<PairSource>) -> Result<()> {
    let real = std::fs::canonicalize(dir).map_err(io_err(dir))?;
    if depth > MAX_SEARCH_DEPTH || !seen.insert(real) {
        return Ok(());
    }
    let (pc1, pc2) = (dir.join("pc1.npy"), dir.join("pc2.npy"));
    if pc1.is_file() && pc2.is_file() {
        let name = dir.strip_prefix(root).unwrap_or(dir).display().to_string();
        let name = if name.is_empty() { dir.file_name().map_or(".".into(), |n| n.to_string_lossy().into_owned()) } else { name };
        out.push(PairSource::Hpl { name, pc1, pc2 });
        return Ok(());
    }
    for p in sorted_entries(dir)? {
        if p.is_dir() {
            find_hpl(&p, root, depth + 1, seen, out)?;
        }
    }
    Ok(())
}

pub(super) fn frame_index(p: &Path, ext: &str) -> Option<u64> {
    if p.extension()? != ext {
        return None;
    }
    p.file_stem()?.to_str()?.parse().ok()
}

/// Find every pair under `dir`, in sorted order. Tried in turn: a simulated sequence
/// (`dir/velodyne/` exists), a KITTI odometry sequence (`dir/*.bin`, `poses.txt`,
/// `calib.txt`, no `flow/`), `*.npz` files directly in `dir`, then directories holding
/// `pc1.npy` + `pc2.npy` (searched recursively). Fails when none is found.
pub fn discover_pairs(dir: &Path) -> Result<Vec<PairSource>> {
    if !dir.is_dir() {
        return Err(Error::file(dir, "not a directory"));
    }
    let velodyne = dir.join("velodyne");
    let mut out = Vec::new();
    if velodyne.is_dir() {
        let scans: Vec<(u64, PathBuf)> =
            sorted_entries(&velodyne)?.into_iter().filter_map(|p| frame_index(&p, "bin").map(|k| (k, p))).collect();
        for w in scans.windows(2) {
            let ((k, scan1), (k1, scan2)) = (&w[0], &w[1]);
            let npy = dir.join("flow").join(format!("{k:06}.npy"));
            let bin = dir.join("flow").join(format!("{k:06}.bin"));
            let flow = if npy.is_file() {
                npy
            } else if bin.is_file() {
                bin
            } else {
                continue;
            };
            if *k1 == k + 1 {
                out.push(PairSource::Simulated { name: format!("{k:06}"), scan1: scan1.clone(), scan2: scan2.clone(), flow });
            }
        }
        if out.is_empty() {
            return Err(Error::file(dir, "velodyne/ has no consecutive scans k, k+1 with flow/k.npy or flow/k.bin"));
        }
        return Ok(out);
    }
    if let Some(pairs) = ego_motion::discover_odometry(dir)? {
        return Ok(pairs);
    }
    for p in sorted_entries(dir)? {
        if p.is_file() && p.extension().is_some_and(|e| e == "npz") {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            out.push(PairSource::Npz { name, path: p });
        }
    }
    if out.is_empty() {
        find_hpl(dir, dir, 0, &mut HashSet::new(), &mut out)?;
    }
    if out.is_empty() {
        return Err(Error::file(
            dir,
            "no scene-flow pairs found (looked for velodyne/ + flow/, *.bin + poses.txt + calib.txt, *.npz, */pc1.npy + pc2.npy)",
        ));
    }
    Ok(out)
}
