//! From per-pair fits to absolute poses.
//!
//! Conventions (SIMULATION.md "Ground-truth scene flow"): with T_k the pose of scan k
//! (world_from_sensor_k) and flow f defined for the points p of scan k, `p + f` is the
//! same physical point in frame-(k+1) coordinates. So Kabsch(p → p + f) fits
//! T_{k+1}⁻¹ T_k, and the odometry increment (pose of frame k+1 in frame k's
//! coordinates) is its inverse, T_k⁻¹ T_{k+1}.

use super::{solve_weighted, Rigid, Solver};
use crate::{Error, Result};

/// The increment T_k⁻¹ T_{k+1} from a fit of p → p + f (the fit's inverse).
pub fn increment_from_fit(fit_p_to_p_plus_f: &Rigid) -> Rigid {
    fit_p_to_p_plus_f.inverse()
}

/// The rigid fit of p → p + f (scan-k points to scan-(k+1) coordinates: the
/// motion of static points) with `solver`; optional prior weights per point.
pub fn fit_of_flow(points: &[[f32; 3]], flow: &[[f32; 3]], weights: Option<&[f64]>, solver: Solver) -> Result<Rigid> {
    if points.len() != flow.len() {
        return Err(Error::invalid(format!("odometry: {} points but {} flow vectors", points.len(), flow.len())));
    }
    let moved: Vec<[f32; 3]> = points.iter().zip(flow).map(|(p, f)| [p[0] + f[0], p[1] + f[1], p[2] + f[2]]).collect();
    solve_weighted(points, &moved, weights, solver)
}

/// Odometry increment of one pair from scan-k points and their flow to scan k+1 (same
/// frame and row order), fitted with `solver`; optional prior weights per point.
pub fn increment_from_flow(points: &[[f32; 3]], flow: &[[f32; 3]], weights: Option<&[f64]>, solver: Solver) -> Result<Rigid> {
    Ok(increment_from_fit(&fit_of_flow(points, flow, weights, solver)?))
}

/// Absolute poses from increments: pose 0 is the identity, pose k+1 = pose k · increment k.
/// Returns `increments.len() + 1` poses.
pub fn chain_increments(increments: &[Rigid]) -> Vec<Rigid> {
    let mut poses = Vec::with_capacity(increments.len() + 1);
    poses.push(Rigid::identity());
    for inc in increments {
        let last = *poses.last().unwrap();
        poses.push(last.compose(inc));
    }
    poses
}

/// The pose after `last` given a sensor-frame increment, chained in the output
/// frame (camera 0 when `tr`, the Velodyne → camera calibration, is given):
/// `halflow odometry`'s rule, so a resumed pose file continues from its own
/// numbers and every caller (CLI, library, binding) writes the same bits.
pub fn next_output_pose(last: &Rigid, increment: &Rigid, tr: Option<&Rigid>) -> Rigid {
    last.compose(&tr.map_or(*increment, |tr| increment.conjugate(tr)))
}

/// The increments between consecutive absolute poses (inverse of [`chain_increments`]).
pub fn increments_of(poses: &[Rigid]) -> Vec<Rigid> {
    poses.windows(2).map(|w| w[0].inverse().compose(&w[1])).collect()
}

/// Sensor (e.g. Velodyne) poses to camera-0 poses with calibration `tr` (velo → cam0):
/// P_cam = Tr · P_velo · Tr⁻¹. The first pose stays the identity.
pub fn to_camera_frame(poses_sensor: &[Rigid], tr: &Rigid) -> Vec<Rigid> {
    poses_sensor.iter().map(|p| p.conjugate(tr)).collect()
}

/// Camera-0 poses back to sensor poses: P_velo = Tr⁻¹ · P_cam · Tr.
pub fn to_sensor_frame(poses_cam: &[Rigid], tr: &Rigid) -> Vec<Rigid> {
    let inv = tr.inverse();
    poses_cam.iter().map(|p| p.conjugate(&inv)).collect()
}

/// Re-express every pose relative to the first one (first pose becomes the identity).
pub fn relative_to_first(poses: &[Rigid]) -> Vec<Rigid> {
    match poses.first() {
        None => Vec::new(),
        Some(first) => {
            let inv = first.inverse();
            poses.iter().map(|p| inv.compose(p)).collect()
        }
    }
}

/// Positions (translations) of poses, for plotting.
pub fn positions(poses: &[Rigid]) -> Vec<[f64; 3]> {
    poses.iter().map(|p| p.translation).collect()
}

/// A KITTI pose file ([`crate::io::read_poses`]) as rigid transforms.
pub fn read_rigid_poses(path: &std::path::Path) -> Result<Vec<Rigid>> {
    Ok(crate::io::read_poses(path)?.iter().map(Rigid::from_matrix).collect())
}
