//! KITTI odometry as an evaluation set: consecutive Velodyne scans whose only ground
//! truth is the ego-motion. With camera-0 poses P (poses.txt) and Tr (calib.txt,
//! Velodyne → camera 0), a static point x of frame i appears at Tr⁻¹ P_j⁻¹ P_i Tr x in
//! frame j; its flow is that minus x. Moving objects do not follow it.

use std::path::{Path, PathBuf};

use super::dataset::{frame_index, sorted_entries};
use super::PairSource;
use crate::odometry::{to_sensor_frame, Rigid};
use crate::{Error, Result};

/// The transform taking static points of frame i (Velodyne coordinates) to frame j's:
/// Tr⁻¹ P_j⁻¹ P_i Tr, from the Velodyne poses Tr⁻¹ P Tr of both frames.
pub fn static_point_motion(tr: &Rigid, cam_pose_i: &Rigid, cam_pose_j: &Rigid) -> Rigid {
    let velo = to_sensor_frame(&[*cam_pose_i, *cam_pose_j], tr);
    velo[1].inverse().compose(&velo[0])
}

/// Flow `motion(x) − x` of every point, computed in f64.
pub fn rigid_flow(points: &[[f32; 3]], motion: &Rigid) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let x = p.map(|v| v as f64);
            let y = motion.apply(x);
            [0, 1, 2].map(|k| (y[k] - x[k]) as f32)
        })
        .collect()
}

/// The KITTI odometry layout: scans `dir/%06d.bin`, `dir/poses.txt` (line k is scan k's
/// pose) and `dir/calib.txt`, and no `dir/flow/` (that is a simulated sequence). `None`
/// when `dir` is not this layout; an error when its poses or calibration are bad.
pub(super) fn discover_odometry(dir: &Path) -> Result<Option<Vec<PairSource>>> {
    let (poses_path, calib_path) = (dir.join("poses.txt"), dir.join("calib.txt"));
    if !poses_path.is_file() || !calib_path.is_file() || dir.join("flow").exists() {
        return Ok(None);
    }
    let scans: Vec<(u64, PathBuf)> =
        sorted_entries(dir)?.into_iter().filter_map(|p| frame_index(&p, "bin").map(|k| (k, p))).collect();
    if scans.is_empty() {
        return Ok(None);
    }
    let tr = Rigid::from_matrix(&crate::io::read_calib_tr(&calib_path)?);
    let poses = crate::odometry::read_rigid_poses(&poses_path)?;
    let mut out = Vec::new();
    for w in scans.windows(2) {
        let ((k, scan1), (k1, scan2)) = (&w[0], &w[1]);
        if *k1 != k + 1 {
            continue;
        }
        let pose = |i: u64| {
            poses.get(i as usize).ok_or_else(|| {
                Error::file(&poses_path, format!("{} poses, but scan {i:06}.bin needs line {}", poses.len(), i + 1))
            })
        };
        let motion = static_point_motion(&tr, pose(*k)?, pose(*k1)?);
        out.push(PairSource::Odometry { name: format!("{k:06}"), scan1: scan1.clone(), scan2: scan2.clone(), motion });
    }
    if out.is_empty() {
        return Err(Error::file(dir, "poses.txt and calib.txt but no consecutive scans k, k+1 (%06d.bin)"));
    }
    Ok(Some(out))
}
