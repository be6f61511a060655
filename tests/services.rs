//! Services end to end on synthetic data: flow → odometry → KITTI metric → picture,
//! and the plain-vs-Cauchy measurement (ignored test; run with `--ignored --nocapture`).

use halflow::odometry::{
    chain_increments, increment_from_flow, kitti_metric, positions, short_length_metric, MetricResult, Rigid, Solver,
    KITTI_LENGTHS, KITTI_STEP,
};
use halflow::rng::SplitMix64;
use halflow::viz::{trajectory_plot, TopView, TrajectoryOptions};

fn gauss(rng: &mut SplitMix64) -> f64 {
    // Box–Muller; 1 − u keeps the log finite.
    let (u, v) = (1.0 - rng.next_f64(), rng.next_f64());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Ground-truth increments (Velodyne frame, pose of k+1 in k) of a curving road at
/// about 1 m/frame ±15 %, curvature as in SIMULATION.md.
fn road_increments(n: usize) -> Vec<Rigid> {
    let mut s = 0.0;
    (0..n)
        .map(|k| {
            let d = 1.0 + 0.15 * (std::f64::consts::TAU * k as f64 / 120.0).sin();
            let kappa =
                0.012 * (std::f64::consts::TAU * s / 160.0 + 0.3).sin() + 0.008 * (std::f64::consts::TAU * s / 70.0 + 1.1).sin();
            s += d;
            Rigid::translation([d, 0.0, 0.0]).compose(&Rigid::rot_z(kappa * d))
        })
        .collect()
}

/// 8192 points of a street (half ground, half building walls) in sensor frame k.
fn street_points(rng: &mut SplitMix64, n: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            if i % 2 == 0 {
                let (a, r) = (rng.next_f64() * std::f64::consts::TAU, 3.0 + 27.0 * rng.next_f64());
                [(r * a.cos()) as f32, (r * a.sin()) as f32, -1.73]
            } else {
                let side = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
                let y = side * (8.0 + 6.0 * rng.next_f64());
                [(60.0 * rng.next_f64() - 30.0) as f32, y as f32, (-1.7 + 7.7 * rng.next_f64()) as f32]
            }
        })
        .collect()
}

/// GT flow of static points for increment `inc`, plus σ noise and a share of ±1 m outliers.
fn noisy_flow(rng: &mut SplitMix64, pts: &[[f32; 3]], inc: &Rigid, sigma: f64, outliers: f64) -> Vec<[f32; 3]> {
    let to_next = inc.inverse();
    pts.iter()
        .map(|p| {
            let q = to_next.apply([p[0] as f64, p[1] as f64, p[2] as f64]);
            let outlier = rng.next_f64() < outliers;
            [0, 1, 2].map(|k| {
                let mut f = q[k] - p[k] as f64 + sigma * gauss(rng);
                if outlier {
                    f += 2.0 * rng.next_f64() - 1.0;
                }
                f as f32
            })
        })
        .collect()
}

/// Runs each solver on the same per-pair synthetic flow; returns GT poses and estimates.
fn run_sequence(frames: usize, sigma: f64, outliers: f64, solvers: &[Solver], seed: u64) -> (Vec<Rigid>, Vec<Vec<Rigid>>) {
    let gt_inc = road_increments(frames - 1);
    let mut rng = SplitMix64::new(seed);
    let mut est_inc = vec![Vec::new(); solvers.len()];
    for inc in &gt_inc {
        let pts = street_points(&mut rng, 8192);
        let flow = noisy_flow(&mut rng, &pts, inc, sigma, outliers);
        for (s, solver) in solvers.iter().enumerate() {
            est_inc[s].push(increment_from_flow(&pts, &flow, None, *solver).unwrap());
        }
    }
    (chain_increments(&gt_inc), est_inc.iter().map(|e| chain_increments(e)).collect())
}

#[test]
fn exact_flow_gives_zero_odometry_error() {
    let (gt, est) = run_sequence(120, 0.0, 0.0, &[Solver::Plain], 1);
    let m = short_length_metric(&gt, &est[0], 1).unwrap();
    assert!(m.n_segments > 100 && m.t_err_pct < 1e-3 && m.r_err_deg_per_100m < 1e-3, "{}", m.summary());
}

#[test]
fn cauchy_odometry_beats_plain_and_plots() {
    let solvers = [Solver::Plain, Solver::cauchy_default()];
    let (gt, est) = run_sequence(120, 0.05, 0.10, &solvers, 2);
    let plain = short_length_metric(&gt, &est[0], 1).unwrap();
    let robust = short_length_metric(&gt, &est[1], 1).unwrap();
    assert!(robust.t_err_pct < 0.5 * plain.t_err_pct, "plain {} / cauchy {}", plain.summary(), robust.summary());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("traj.png");
    let opts = TrajectoryOptions { size: 400, view: TopView::Velodyne, ..Default::default() };
    trajectory_plot(Some(&positions(&gt)), &positions(&est[0]), &opts).unwrap().save_png(&path).unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() > 100);
}

fn row(name: &str, m: &MetricResult) -> String {
    format!("{name:<34} {:>8.3} {:>10.3}   ({} segments)", m.t_err_pct, m.r_err_deg_per_100m, m.n_segments)
}

/// The measurement for the report: SIMULATION.md's table setting (8192 points, σ = 5 cm,
/// 10 % outliers ±1 m) on a 1.1 km synthetic road, KITTI metric.
#[test]
#[ignore]
fn measure_plain_vs_cauchy() {
    let solvers = [
        Solver::Plain,
        Solver::Cauchy { c: 0.1, iters: 1 },
        Solver::Cauchy { c: 0.1, iters: 2 },
        Solver::Cauchy { c: 0.1, iters: 3 },
        Solver::Cauchy { c: 0.1, iters: 5 },
        Solver::Cauchy { c: 0.2, iters: 3 },
    ];
    let t0 = std::time::Instant::now();
    let (gt, est) = run_sequence(1101, 0.05, 0.10, &solvers, 3);
    println!("{} pairs in {:.1} s (all solvers)", gt.len() - 1, t0.elapsed().as_secs_f64());
    println!("{:<34} {:>8} {:>10}", "σ=5cm, 10% outliers ±1m", "t_err %", "r °/100m");
    for (s, e) in solvers.iter().zip(&est) {
        println!("{}", row(&format!("{s:?}"), &kitti_metric(&gt, e, &KITTI_LENGTHS, KITTI_STEP).unwrap()));
    }
    let (gt, est) = run_sequence(1101, 0.05, 0.0, &solvers[..2], 4);
    for (s, e) in solvers.iter().zip(&est) {
        println!("{}", row(&format!("no outliers, {s:?}"), &kitti_metric(&gt, e, &KITTI_LENGTHS, KITTI_STEP).unwrap()));
    }
}
