//! A ground truth checked before a run is scored against it: `halflow
//! odometry --gt` calls [`check_ground_truth`] before the first scan is
//! read, so a file that reads fine but cannot be scored fails at once and
//! writes nothing.

use super::{first_non_finite, kitti_or_short_metric, trajectory_distances, Rigid};
use crate::io::poses::check_rotation;
use crate::io::MAX_COORDINATE;

/// Checks that `gt` can score an estimate of `scans` poses with
/// [`kitti_or_short_metric`]: one pose per scan, every pose finite, rigid
/// ([`check_rotation`]) and within [`MAX_COORDINATE`] metres of the origin,
/// and a path long enough for the metric (it is scored against itself, so
/// any failure of the metric on this ground truth shows here). The message
/// names the first bad pose (1-based), for the caller to prefix with the
/// file.
pub fn check_ground_truth(gt: &[Rigid], scans: usize) -> std::result::Result<(), String> {
    if gt.len() != scans {
        return Err(format!("{} poses for {scans} scans (the ground truth needs one pose per scan)", gt.len()));
    }
    if let Some(k) = first_non_finite(gt) {
        return Err(format!("pose {} holds a NaN or infinite number", k + 1));
    }
    for (k, pose) in gt.iter().enumerate() {
        let far = pose.translation.iter().fold(0f64, |m, v| m.max(v.abs()));
        if far > MAX_COORDINATE {
            return Err(format!("pose {}: a translation of {far:e} m is beyond the {MAX_COORDINATE:e} m limit", k + 1));
        }
        check_rotation(&pose.to_matrix()).map_err(|e| format!("pose {}: {e}", k + 1))?;
    }
    let path = trajectory_distances(gt).last().copied().unwrap_or(0.0);
    kitti_or_short_metric(gt, gt).map(drop).map_err(|e| {
        format!("cannot be scored (path {path:.3} m long): {}", e.to_string().trim_start_matches("odometry metric: "))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, step: f64) -> Vec<Rigid> {
        (0..n).map(|k| Rigid { translation: [k as f64 * step, 0.0, 0.0], ..Rigid::identity() }).collect()
    }

    #[test]
    fn a_scorable_ground_truth_passes() {
        assert_eq!(check_ground_truth(&line(4, 0.7), 4), Ok(()));
        // Long enough for the KITTI lengths too.
        assert_eq!(check_ground_truth(&line(200, 1.0), 200), Ok(()));
    }

    #[test]
    fn what_cannot_be_scored_is_named() {
        let e = check_ground_truth(&line(3, 0.7), 4).unwrap_err();
        assert_eq!(e, "3 poses for 4 scans (the ground truth needs one pose per scan)");
        assert!(check_ground_truth(&line(5, 0.7), 4).unwrap_err().starts_with("5 poses for 4 scans"));
        let e = check_ground_truth(&line(4, 0.0), 4).unwrap_err();
        assert_eq!(e, "cannot be scored (path 0.000 m long): GT path length 0.000 m is too short");
        let mut far = line(4, 0.7);
        far[2].translation[1] = 1e30;
        assert_eq!(check_ground_truth(&far, 4).unwrap_err(), "pose 3: a translation of 1e30 m is beyond the 1e14 m limit");
        let mut nan = line(4, 0.7);
        nan[1].translation[0] = f64::NAN;
        assert_eq!(check_ground_truth(&nan, 4).unwrap_err(), "pose 2 holds a NaN or infinite number");
        let mut sheared = line(4, 0.7);
        sheared[3] =
            Rigid::from_matrix(&[[1.0, 0.1, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]);
        assert!(check_ground_truth(&sheared, 4).unwrap_err().starts_with("pose 4: not a rigid transform"));
    }
}
