//! `halflow odometry` and `halflow score-poses` end to end: pose files written,
//! several solvers from one network pass, resume, and the scoring contract.

use std::path::Path;

mod cli_support;
use cli_support::*;

fn read_poses(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect()).collect()
}

#[test]
fn odometry_on_fixture_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let seq = fixture("kitti-odometry-00");
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let (calib, gt) = (s(&seq.join("calib.txt")), s(&seq.join("poses.txt")));
    let o = halflow(&["odometry", &s(&seq), "--calib", &calib, "--gt", &gt, "-o", "poses.txt", "--plot", "traj.png"], d);
    assert_ok(&o, "odometry");
    let poses = read_poses(&d.join("poses.txt"));
    assert_eq!(poses.len(), 4);
    assert!(poses.iter().all(|p| p.len() == 12));
    assert_eq!(poses[0], [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    assert!(poses.iter().flatten().all(|v| v.is_finite()));
    assert!(stdout(&o).contains("NOT the KITTI metric"), "{}", stdout(&o));
    let (w, h) = png_size(&d.join("traj.png"));
    assert!(w > 100 && h > 100);

    assert!(!stderr(&o).contains("different frames"), "{}", stderr(&o));

    // KITTI's camera-frame poses against Velodyne-frame output: a note, not silence.
    let o = halflow(&["odometry", &s(&seq), "--gt", &gt, "--solver", "plain", "-o", "velo.txt"], d);
    assert_ok(&o, "odometry --gt without --calib");
    let err = stderr(&o);
    assert!(err.contains("travels along z, these poses along x") && err.contains("--calib"), "{err}");

    let o = halflow(&["odometry", &s(&seq), "--solver", "plain", "-o", "plain.txt"], d);
    assert_ok(&o, "odometry --solver plain");
    let plain = read_poses(&d.join("plain.txt"));
    assert_eq!(plain.len(), 4);
    assert!(plain.iter().flatten().all(|v| v.is_finite()));

    // An interrupted run leaves a valid prefix; --resume completes it to the same poses.
    let full = std::fs::read_to_string(d.join("poses.txt")).unwrap();
    let prefix: String = full.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(d.join("resumed.txt"), prefix).unwrap();
    let o = halflow(&["odometry", &s(&seq), "--calib", &calib, "-o", "resumed.txt", "--resume"], d);
    assert_ok(&o, "odometry --resume");
    assert!(stderr(&o).contains("resuming after 2 poses"), "{}", stderr(&o));
    let resumed = read_poses(&d.join("resumed.txt"));
    for (a, b) in resumed.iter().zip(&poses) {
        for (x, y) in a.iter().zip(b) {
            // Resuming maps the camera-frame prefix back through KITTI's Tr, which is
            // orthonormal only to ~1e-7 (inverse by transpose): round-off, not drift.
            assert!((x - y).abs() < 1e-5, "resumed poses differ from the uninterrupted run: {a:?} vs {b:?}");
        }
    }
    assert_eq!(resumed.len(), 4);
}

#[test]
fn odometry_fits_several_solvers_from_one_pass() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let seq = fixture("kitti-odometry-00");
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let (scans, calib, gt) = (s(&seq), s(&seq.join("calib.txt")), s(&seq.join("poses.txt")));
    let run = |solvers: &str, out: &str, extra: &[&str]| {
        let mut args = vec!["odometry", &scans, "--calib", &calib, "--solver", solvers, "-o", out];
        args.extend_from_slice(extra);
        halflow(&args, d)
    };
    let o = run("plain,cauchy", "ours.txt", &["--gt", &gt]);
    assert_ok(&o, "odometry --solver plain,cauchy");
    let (plain, cauchy) = (read_poses(&d.join("ours.txt")), read_poses(&d.join("ours-cauchy.txt")));
    assert_eq!((plain.len(), cauchy.len()), (4, 4));
    assert_ne!(plain, cauchy, "the two solvers gave identical poses");
    let out = stdout(&o);
    for solver in ["plain", "cauchy"] {
        assert!(out.lines().any(|l| l.starts_with(&format!("{solver}: ")) && l.contains("t_err")), "no {solver} score:\n{out}");
    }

    // Same flow: the plain fit equals a plain-only run's, digit for digit.
    assert_ok(&run("plain", "alone.txt", &[]), "odometry --solver plain");
    assert_eq!(std::fs::read(d.join("alone.txt")).unwrap(), std::fs::read(d.join("ours.txt")).unwrap());

    // Interrupted between the two writes: both continue from the shorter.
    let full_cauchy = std::fs::read_to_string(d.join("ours-cauchy.txt")).unwrap();
    let prefix: String = full_cauchy.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(d.join("ours-cauchy.txt"), prefix).unwrap();
    let o = run("plain,cauchy", "ours.txt", &["--resume"]);
    assert_ok(&o, "odometry --resume with two solvers");
    assert!(stderr(&o).contains("resuming after 2 poses"), "{}", stderr(&o));
    for (file, want) in [("ours.txt", &plain), ("ours-cauchy.txt", &cauchy)] {
        let got = read_poses(&d.join(file));
        assert_eq!(got.len(), 4, "{file}");
        // The prefix goes back through KITTI's Tr (orthonormal to ~1e-7): round-off only.
        let worst = got.iter().flatten().zip(want.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-5, "{file}: resumed poses differ by {worst}");
    }

    let o = run("plain,plain", "twice.txt", &[]);
    assert!(!o.status.success() && stderr(&o).contains("twice"), "{}", stderr(&o));
}

/// KITTI pose lines of a straight drive along x, `step_m` per frame.
/// A scan in the middle of a folder with no point in front of the sensor
/// fails before any pose is written, naming that scan.
#[test]
fn odometry_names_a_scan_outside_the_region_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let seq = fixture("kitti-odometry-00");
    std::fs::create_dir(d.join("seq")).unwrap();
    for n in 0..3 {
        let name = format!("{n:06}.bin");
        std::fs::copy(seq.join(&name), d.join("seq").join(&name)).unwrap();
    }
    // Scan 1 turned around: every point behind the sensor (Velodyne x < 0).
    let bytes = std::fs::read(d.join("seq/000001.bin")).unwrap();
    let mut rec: Vec<f32> = bytemuck::cast_slice::<u8, f32>(&bytes).to_vec();
    for r in rec.chunks_exact_mut(4) {
        r[0] = -r[0].abs() - 0.1;
    }
    std::fs::write(d.join("seq/000001.bin"), bytemuck::cast_slice(&rec)).unwrap();
    assert_clean_failure(d, &["odometry", "seq", "-o", "poses.txt"], "poses.txt", "000001.bin", "inside the region");
    let o = halflow(&["odometry", "seq", "-o", "poses.txt"], d);
    assert!(stderr(&o).contains("--no-region"), "{}", stderr(&o));
}

fn write_straight(path: &Path, n: usize, step_m: f64) {
    let lines: String = (0..n).map(|i| format!("1 0 0 {} 0 1 0 0 0 0 1 0\n", i as f64 * step_m)).collect();
    std::fs::write(path, lines).unwrap();
}

#[test]
fn score_poses_prints_the_kitti_metric() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_straight(&d.join("gt.txt"), 1001, 1.0);
    write_straight(&d.join("est.txt"), 1001, 0.97);
    let o = halflow(&["score-poses", "est.txt", "--gt", "gt.txt", "--json", "score.json"], d);
    assert_ok(&o, "score-poses");
    let out = stdout(&o);
    assert!(out.contains("KITTI metric: t_err 3.") && !out.contains("NOT the KITTI"), "{out}");
    assert!(out.lines().any(|l| l.trim_start().starts_with("800 m")), "no per-length row for 800 m:\n{out}");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("score.json")).unwrap()).unwrap();
    let t = json["metric"]["t_err_pct"].as_f64().unwrap();
    assert!(t > 3.0 && t < 3.1, "{json}");
    assert_eq!(json["metric"]["kind"], "kitti");
    assert_eq!(json["metric"]["per_length"].as_array().unwrap().len(), 8);

    // Against itself: zero error.
    let o = halflow(&["score-poses", "gt.txt", "--gt", "gt.txt"], d);
    assert_ok(&o, "score-poses on itself");
    assert!(stdout(&o).contains("t_err 0.0000 %"), "{}", stdout(&o));

    // A ground truth that starts turned and elsewhere (poses = G * P): the metric
    // and the frame note look at the motion, not at where the first pose sits.
    let turned: String = (0..1001).map(|i| format!("0 -1 0 30 1 0 0 {} 0 0 1 5\n", 100.0 + i as f64)).collect();
    std::fs::write(d.join("gt-turned.txt"), turned).unwrap();
    let o = halflow(&["score-poses", "gt.txt", "--gt", "gt-turned.txt"], d);
    assert_ok(&o, "score-poses against a turned ground truth");
    assert!(stdout(&o).contains("t_err 0.0000 %"), "{}", stdout(&o));
    assert!(!stderr(&o).contains("different frames"), "{}", stderr(&o));
    // Travelling along z against x (KITTI camera 0 against Velodyne): a note.
    let along_z: String = (0..1001).map(|i| format!("1 0 0 0 0 1 0 0 0 0 1 {i}\n")).collect();
    std::fs::write(d.join("gt-z.txt"), along_z).unwrap();
    let o = halflow(&["score-poses", "gt.txt", "--gt", "gt-z.txt"], d);
    assert_ok(&o, "score-poses against another frame");
    assert!(stderr(&o).contains("travels along z, these poses along x") && stderr(&o).contains("--calib"), "{}", stderr(&o));

    // Too short for 100 m: the labelled short-length metric.
    write_straight(&d.join("gt50.txt"), 50, 1.0);
    write_straight(&d.join("est50.txt"), 50, 0.97);
    let o = halflow(&["score-poses", "est50.txt", "--gt", "gt50.txt"], d);
    assert_ok(&o, "score-poses on a short sequence");
    assert!(stdout(&o).contains("NOT the KITTI metric"), "{}", stdout(&o));
}

#[test]
fn score_poses_bad_inputs_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_straight(&d.join("gt.txt"), 20, 1.0);
    write_straight(&d.join("short.txt"), 19, 1.0);
    std::fs::write(d.join("bad.txt"), "1 0 0\n").unwrap();
    let args = |est: &'static str, gt: &'static str| ["score-poses", est, "--gt", gt, "--json", "s.json"];
    assert_clean_failure(d, &args("short.txt", "gt.txt"), "s.json", "short.txt", "19 poses");
    assert_clean_failure(d, &args("missing.txt", "gt.txt"), "s.json", "missing.txt", "no such file");
    assert_clean_failure(d, &args("gt.txt", "missing.txt"), "s.json", "missing.txt", "no such file");
    assert_clean_failure(d, &args("bad.txt", "gt.txt"), "s.json", "bad.txt", "expected 12 numbers");
}
