//! The KITTI odometry devkit metric (evaluate_odometry.cpp), exactly as
//! SIMULATION.md "KITTI odometry devkit metric (exact)" writes it down, and a clearly
//! labelled short-length variant for sequences under 100 m.

use super::{relative_to_first, Rigid};
use crate::{Error, Result};
use serde::Serialize;

/// The devkit's segment lengths in metres.
pub const KITTI_LENGTHS: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// The devkit's first-frame step (every 10th frame, one second at 10 Hz).
pub const KITTI_STEP: usize = 10;

/// Which metric a [`MetricResult`] holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricKind {
    /// Lengths 100..800 m and step 10: the KITTI benchmark metric.
    Kitti,
    /// Any other lengths/step (e.g. [`short_length_metric`]): NOT comparable to KITTI numbers.
    Custom,
}

/// Errors of one segment length.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LengthError {
    /// The segment length (metres).
    pub length_m: f64,
    /// Mean translation error, percent of the length.
    pub t_err_pct: f64,
    /// Mean rotation error, degrees per 100 m.
    pub r_err_deg_per_100m: f64,
    /// Segments of this length in the sequence.
    pub n_segments: usize,
}

/// The pooled score: plain mean over every (first frame, length) segment.
/// `t_err_pct` and `r_err_deg_per_100m` are NaN when `n_segments` is 0.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MetricResult {
    /// The KITTI metric or a custom variant.
    pub kind: MetricKind,
    /// 100 · mean(|t(E)| / len).
    pub t_err_pct: f64,
    /// mean(angle(E) / len) in degrees per 100 m.
    pub r_err_deg_per_100m: f64,
    /// Segments scored, all lengths together.
    pub n_segments: usize,
    /// The segment lengths used (metres).
    pub lengths_m: Vec<f64>,
    /// Frames between segment starts.
    pub step: usize,
    /// GT path length (sum of GT frame-to-frame distances).
    pub path_length_m: f64,
    /// The errors of each length in `lengths_m`.
    pub per_length: Vec<LengthError>,
}

impl MetricResult {
    /// One line for humans, saying which metric it is and why there may be no segments.
    pub fn summary(&self) -> String {
        let label = match self.kind {
            MetricKind::Kitti => "KITTI metric".to_string(),
            MetricKind::Custom => format!(
                "short-length metric (lengths {}), NOT the KITTI metric",
                self.lengths_m.iter().map(|l| format!("{l}")).collect::<Vec<_>>().join("/")
            ),
        };
        if self.n_segments == 0 {
            let shortest = self.lengths_m.iter().cloned().fold(f64::INFINITY, f64::min);
            return format!(
                "{label}: no segments (GT path {:.1} m is not longer than the shortest length {shortest} m)",
                self.path_length_m
            );
        }
        format!(
            "{label}: t_err {:.4} %, r_err {:.4} deg/100m over {} segments (path {:.1} m)",
            self.t_err_pct, self.r_err_deg_per_100m, self.n_segments, self.path_length_m
        )
    }
}

/// Index of the first pose with a NaN or infinite entry.
pub fn first_non_finite(poses: &[Rigid]) -> Option<usize> {
    poses.iter().position(|p| p.to_kitti_row().iter().any(|v| !v.is_finite()))
}

/// Cumulative GT path length per frame (devkit trajectoryDistances).
pub fn trajectory_distances(poses: &[Rigid]) -> Vec<f64> {
    let mut dist = Vec::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        if i == 0 {
            dist.push(0.0);
        } else {
            let a = poses[i - 1].translation;
            let b = p.translation;
            let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            dist.push(dist[i - 1] + d);
        }
    }
    dist
}

/// The devkit metric on absolute poses (both in the same frame, e.g. camera 0, one per
/// scan, N_est = N_gt). Use `KITTI_LENGTHS` and `KITTI_STEP` for the benchmark metric.
pub fn kitti_metric(gt: &[Rigid], est: &[Rigid], lengths: &[f64], step: usize) -> Result<MetricResult> {
    if gt.len() != est.len() {
        return Err(Error::invalid(format!(
            "odometry metric: {} ground-truth poses but {} estimated poses",
            gt.len(),
            est.len()
        )));
    }
    if step == 0 || lengths.iter().any(|l| l.is_nan() || *l <= 0.0) {
        return Err(Error::invalid("odometry metric: step and lengths must be positive"));
    }
    for (which, poses) in [("ground-truth", gt), ("estimated", est)] {
        if let Some(k) = first_non_finite(poses) {
            return Err(Error::invalid(format!("odometry metric: {which} pose {} is not finite", k + 1)));
        }
    }
    let dist = trajectory_distances(gt);
    let mut per_length: Vec<LengthError> =
        lengths.iter().map(|&l| LengthError { length_m: l, t_err_pct: 0.0, r_err_deg_per_100m: 0.0, n_segments: 0 }).collect();
    let (mut t_sum, mut r_sum, mut n) = (0.0, 0.0, 0usize);
    for first in (0..gt.len()).step_by(step) {
        for (li, &len) in lengths.iter().enumerate() {
            // First frame whose distance exceeds dist[first] + len; none: skip the pair.
            // The distances never decrease, so a binary search finds it: O(n log n) in all.
            let last = first + dist[first..].partition_point(|&d| d <= dist[first] + len);
            if last == gt.len() {
                continue;
            }
            let delta_gt = gt[first].inverse().compose(&gt[last]);
            let delta_est = est[first].inverse().compose(&est[last]);
            let e = delta_est.inverse().compose(&delta_gt);
            let r_err = e.rotation_angle() / len;
            let t_err = e.translation_norm() / len;
            t_sum += t_err;
            r_sum += r_err;
            n += 1;
            let pl = &mut per_length[li];
            pl.t_err_pct += t_err;
            pl.r_err_deg_per_100m += r_err;
            pl.n_segments += 1;
        }
    }
    let to_pct = |sum: f64, n: usize| if n == 0 { f64::NAN } else { 100.0 * sum / n as f64 };
    let to_deg100 = |sum: f64, n: usize| if n == 0 { f64::NAN } else { sum / n as f64 * 100.0 * 180.0 / std::f64::consts::PI };
    for pl in &mut per_length {
        pl.t_err_pct = to_pct(pl.t_err_pct, pl.n_segments);
        pl.r_err_deg_per_100m = to_deg100(pl.r_err_deg_per_100m, pl.n_segments);
    }
    if n > 0 && !(t_sum.is_finite() && r_sum.is_finite()) {
        return Err(Error::invalid("odometry metric: the errors are not finite (poses that are not rigid transforms?)"));
    }
    let kind = if lengths == KITTI_LENGTHS && step == KITTI_STEP { MetricKind::Kitti } else { MetricKind::Custom };
    Ok(MetricResult {
        kind,
        t_err_pct: to_pct(t_sum, n),
        r_err_deg_per_100m: to_deg100(r_sum, n),
        n_segments: n,
        lengths_m: lengths.to_vec(),
        step,
        path_length_m: dist.last().copied().unwrap_or(0.0),
        per_length,
    })
}

/// Segment lengths for a short sequence: i/8 of the GT path length for i = 1..8, rounded
/// down to whole metres (to 0.1 m under 8 m), duplicates and zeros dropped. The 8/8 length
/// gives at most the segment starting at frame 0.
pub fn short_lengths(path_length_m: f64) -> Vec<f64> {
    let quantum = if path_length_m >= 8.0 { 1.0 } else { 0.1 };
    let mut out: Vec<f64> = Vec::new();
    for i in 1..=8 {
        // The 1e-9 keeps exact multiples (0.3 / 0.1 = 2.999…) from rounding down a step.
        let l = (path_length_m * i as f64 / 8.0 / quantum + 1e-9).floor() * quantum;
        let l = (l * 10.0).round() / 10.0;
        if l > 0.0 && out.last() != Some(&l) {
            out.push(l);
        }
    }
    out
}

/// The devkit's formulas with [`short_lengths`] of this GT path: for sequences too short
/// for the KITTI metric. The result's kind is `Custom` ("short-length, not the KITTI
/// metric"); its numbers are not comparable to published KITTI scores.
pub fn short_length_metric(gt: &[Rigid], est: &[Rigid], step: usize) -> Result<MetricResult> {
    let path = trajectory_distances(gt).last().copied().unwrap_or(0.0);
    let lengths = short_lengths(path);
    if lengths.is_empty() {
        return Err(Error::invalid(format!("odometry metric: GT path length {path:.3} m is too short")));
    }
    let mut r = kitti_metric(gt, est, &lengths, step)?;
    r.kind = MetricKind::Custom;
    Ok(r)
}

/// The score `halflow odometry --gt` and `halflow score-poses` print: the KITTI
/// metric (100..800 m, step 10) of `est` against `gt` (same frame, one pose
/// per scan), or, when the GT path is too short for any KITTI segment, the
/// [`short_length_metric`] (step 1, kind `Custom`). Both are re-expressed
/// relative to their first pose (the metric does not depend on it).
pub fn kitti_or_short_metric(gt: &[Rigid], est: &[Rigid]) -> Result<MetricResult> {
    let (gt, est) = (relative_to_first(gt), relative_to_first(est));
    let m = kitti_metric(&gt, &est, &KITTI_LENGTHS, KITTI_STEP)?;
    if m.n_segments > 0 {
        return Ok(m);
    }
    short_length_metric(&gt, &est, 1)
}
