use super::*;

/// Straight line along camera z (forward), `step_m` per frame.
fn straight(n: usize, step_m: f64) -> Vec<Rigid> {
    (0..n).map(|i| Rigid::translation([0.0, 0.0, i as f64 * step_m])).collect()
}

/// Expected pooled mean of `f(len)` over the devkit's (first, len) pairs for a straight
/// line at 1 m/frame with `n` frames: last = first + len + 1 (distance must EXCEED len).
fn expected_mean(n: usize, lengths: &[f64], step: usize, f: impl Fn(f64) -> f64) -> (f64, usize) {
    let (mut sum, mut count) = (0.0, 0);
    for first in (0..n).step_by(step) {
        for &len in lengths {
            if first + len as usize + 1 < n {
                sum += f(len);
                count += 1;
            }
        }
    }
    (sum / count as f64, count)
}

#[test]
fn scale_error_gives_known_t_err() {
    let n = 1001;
    let gt = straight(n, 1.0);
    let est = straight(n, 0.97);
    let r = kitti_metric(&gt, &est, &KITTI_LENGTHS, KITTI_STEP).unwrap();
    // Each segment drives len + 1 m; the estimate is 3 % short of it.
    let (want, count) = expected_mean(n, &KITTI_LENGTHS, 10, |len| 100.0 * 0.03 * (len + 1.0) / len);
    assert_eq!(r.kind, MetricKind::Kitti);
    assert_eq!(r.n_segments, count);
    assert!((r.t_err_pct - want).abs() < 1e-9, "{} vs {want}", r.t_err_pct);
    assert!(r.r_err_deg_per_100m.abs() < 1e-12);
    assert_eq!(r.per_length.len(), 8);
    assert_eq!(r.per_length.iter().map(|l| l.n_segments).sum::<usize>(), count);
    // 800 m segments: first frames 0..=190 → 20 of them.
    assert_eq!(r.per_length[7].n_segments, 20);
}

#[test]
fn yaw_drift_gives_known_r_err() {
    let n = 901;
    let omega = 1e-4; // rad per frame about the camera y (vertical) axis
    let gt = straight(n, 1.0);
    let inc = Rigid::translation([0.0, 0.0, 1.0]).compose(&Rigid::rot_y(omega));
    let est = chain_increments(&vec![inc; n - 1]);
    let r = kitti_metric(&gt, &est, &KITTI_LENGTHS, KITTI_STEP).unwrap();
    let deg100 = 100.0 * 180.0 / std::f64::consts::PI;
    let (want, count) = expected_mean(n, &KITTI_LENGTHS, 10, |len| omega * (len + 1.0) / len * deg100);
    assert_eq!(r.n_segments, count);
    assert!((r.r_err_deg_per_100m - want).abs() < 1e-9 * want.max(1.0), "{} vs {want}", r.r_err_deg_per_100m);
    assert!(r.t_err_pct > 0.0);
}

#[test]
fn too_short_reports_zero_segments() {
    let gt = straight(100, 1.0); // 99 m path
    let r = kitti_metric(&gt, &gt, &KITTI_LENGTHS, KITTI_STEP).unwrap();
    assert_eq!(r.n_segments, 0);
    assert!(r.t_err_pct.is_nan() && r.r_err_deg_per_100m.is_nan());
    assert!(r.summary().contains("no segments"), "{}", r.summary());
    // Exactly 100 m is still not enough: distance must exceed the length.
    let r = kitti_metric(&straight(101, 1.0), &straight(101, 1.0), &KITTI_LENGTHS, 10).unwrap();
    assert_eq!(r.n_segments, 0);
    let r = kitti_metric(&straight(102, 1.0), &straight(102, 1.0), &KITTI_LENGTHS, 10).unwrap();
    assert_eq!(r.n_segments, 1);
    assert_eq!(r.t_err_pct, 0.0);
}

#[test]
fn metric_rejects_mismatched_lengths() {
    assert!(kitti_metric(&straight(10, 1.0), &straight(9, 1.0), &KITTI_LENGTHS, 10).is_err());
    assert!(kitti_metric(&straight(10, 1.0), &straight(10, 1.0), &KITTI_LENGTHS, 0).is_err());
}

#[test]
fn short_length_metric_is_labelled_and_consistent() {
    assert_eq!(short_lengths(49.0), vec![6.0, 12.0, 18.0, 24.0, 30.0, 36.0, 42.0, 49.0]);
    assert_eq!(short_lengths(4.0), vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]);
    let gt = straight(50, 1.0); // 49 m
    let est = straight(50, 0.97);
    let r = short_length_metric(&gt, &est, 1).unwrap();
    assert_eq!(r.kind, MetricKind::Custom);
    assert!(r.summary().contains("NOT the KITTI metric"));
    // 49 m segment: last frame would need distance > 49 m, which 50 frames do not reach.
    assert_eq!(r.per_length[7].n_segments, 0);
    let (want, count) = expected_mean(50, &r.lengths_m, 1, |len| 100.0 * 0.03 * (len + 1.0) / len);
    assert_eq!(r.n_segments, count);
    assert!((r.t_err_pct - want).abs() < 1e-9);
    assert!(short_length_metric(&straight(1, 1.0), &straight(1, 1.0), 1).is_err());
}

#[test]
fn kitti_or_short_metric_falls_back_only_for_short_paths() {
    let long = kitti_or_short_metric(&straight(1001, 1.0), &straight(1001, 0.97)).unwrap();
    assert_eq!(long.kind, MetricKind::Kitti);
    assert_eq!(long, kitti_metric(&straight(1001, 1.0), &straight(1001, 0.97), &KITTI_LENGTHS, KITTI_STEP).unwrap());
    let short = kitti_or_short_metric(&straight(50, 1.0), &straight(50, 0.97)).unwrap();
    assert_eq!(short.kind, MetricKind::Custom);
    assert_eq!(short.step, 1);
    assert!(short.n_segments > 0 && (short.t_err_pct - 3.0).abs() < 1.0, "{short:?}");
    assert!(kitti_or_short_metric(&straight(50, 1.0), &straight(49, 1.0)).is_err());
}

#[test]
fn metric_on_200000_poses_matches_the_formula() {
    // The segment search is a binary search; a linear scan per segment made this quadratic.
    let n = 200_000;
    let gt = straight(n, 1.0);
    let est = straight(n, 0.97);
    let r = kitti_metric(&gt, &est, &KITTI_LENGTHS, KITTI_STEP).unwrap();
    let (want, count) = expected_mean(n, &KITTI_LENGTHS, 10, |len| 100.0 * 0.03 * (len + 1.0) / len);
    assert_eq!(r.n_segments, count);
    assert!((r.t_err_pct - want).abs() < 1e-9, "{} vs {want}", r.t_err_pct);
    let short = short_length_metric(&gt[..20_000], &est[..20_000], 1).unwrap();
    let (want, count) = expected_mean(20_000, &short.lengths_m, 1, |len| 100.0 * 0.03 * (len + 1.0) / len);
    assert_eq!(short.n_segments, count);
    assert!((short.t_err_pct - want).abs() < 1e-9);
}

#[test]
fn metric_refuses_non_finite_poses_and_results() {
    let gt = straight(200, 1.0);
    let mut est = straight(200, 1.0);
    est[150].translation[1] = f64::NAN;
    let err = kitti_metric(&gt, &est, &KITTI_LENGTHS, KITTI_STEP).unwrap_err().to_string();
    assert!(err.contains("estimated pose 151"), "{err}");
    assert_eq!(first_non_finite(&est), Some(150));
    let mut gt_inf = gt.clone();
    gt_inf[3].rotation[0][0] = f64::INFINITY;
    assert!(kitti_or_short_metric(&gt_inf, &gt).is_err());
    // Finite but enormous: the error of the segment 0..101 overflows to infinity.
    let mut huge = straight(200, 1.0);
    huge[101].translation = [f64::MAX, f64::MAX, 0.0];
    assert!(kitti_metric(&gt, &huge, &KITTI_LENGTHS, KITTI_STEP).is_err());
}
