//! The `halflow` binary end to end: bad inputs fail with one `error:` line
//! and leave no output behind; `flow`, `odometry`, `eval`, `convert` and
//! `info` work on real scans and the official-graph fixture (lavapipe is
//! enough; each network run costs a few seconds in debug builds). Odometry
//! and score-poses: cli_odometry.rs.

use std::path::Path;

use halflow::rng::SplitMix64;

mod cli_support;
use cli_support::*;

/// The repo's KITTI scans `data/kitti-00/00000N.bin`.
fn kitti(n: u32) -> String {
    format!("{}/data/kitti-00/{n:06}.bin", env!("CARGO_MANIFEST_DIR"))
}

/// KITTI-format records x, y, z, reflectance.
fn write_bin(path: &Path, points: &[[f32; 3]]) {
    let rec: Vec<f32> = points.iter().flat_map(|p| [p[0], p[1], p[2], 0.0]).collect();
    std::fs::write(path, bytemuck::cast_slice(&rec)).unwrap();
}

fn read_bin_points(path: &str) -> Vec<[f32; 3]> {
    let bytes = std::fs::read(path).unwrap();
    bytemuck::cast_slice::<u8, f32>(&bytes).chunks_exact(4).map(|r| [r[0], r[1], r[2]]).collect()
}

fn read_npy(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let npy = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    let shape = npy.shape().to_vec();
    (shape, npy.into_vec::<f32>().unwrap())
}

fn write_npy(path: &Path, rows: &[[f32; 3]]) {
    halflow::io::write_npy_f32(path, rows).unwrap();
}

/// "kept K of N PC1 points" from `flow`'s report.
fn kept_count(err: &str) -> usize {
    let line = err.lines().find(|l| l.starts_with("kept ")).unwrap_or_else(|| panic!("no 'kept' line in:\n{err}"));
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

fn finite_rows(v: &[f32]) -> usize {
    v.chunks_exact(3).filter(|r| r.iter().all(|x| x.is_finite())).count()
}

// ---------------------------------------------------------------- bad inputs

#[test]
fn flow_missing_input_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    assert_clean_failure(
        dir.path(),
        &["flow", "missing.bin", &kitti(1), "-o", "out.npy"],
        "out.npy",
        "missing.bin",
        "no such file",
    );
}

#[test]
fn flow_empty_input_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("empty.bin"), b"").unwrap();
    assert_clean_failure(dir.path(), &["flow", "empty.bin", &kitti(1), "-o", "out.npy"], "out.npy", "empty.bin", "no points");
}

#[test]
fn flow_bin_of_odd_size_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("odd.bin"), vec![0u8; 1001]).unwrap();
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), "odd.bin", "-o", "out.npy"],
        "out.npy",
        "odd.bin",
        "not a multiple of 16",
    );
}

#[test]
fn flow_all_nan_input_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    write_bin(&dir.path().join("nan.bin"), &[[f32::NAN, 0.0, 1.0], [0.0, f32::INFINITY, 1.0], [f32::NAN; 3]]);
    assert_clean_failure(dir.path(), &["flow", "nan.bin", &kitti(1), "-o", "out.npy"], "out.npy", "nan.bin", "non-finite");
}

#[test]
fn flow_unknown_input_extension_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("cloud.xyz"), b"1 2 3\n").unwrap();
    assert_clean_failure(dir.path(), &["flow", &kitti(0), "cloud.xyz", "-o", "out.npy"], "out.npy", "cloud.xyz", "extension");
}

#[test]
fn flow_on_a_cloud_outside_the_region_names_it_and_the_options() {
    // PCL's car6.pcd: every point at z -7..-5 (behind the sensor when read in
    // the network frame, below the ground when read as Velodyne).
    let dir = tempfile::tempdir().unwrap();
    let car = fixture("peer-formats/pcl-car6.pcd");
    std::fs::copy(&car, dir.path().join("car6.pcd")).unwrap();
    for frame in ["net", "velodyne"] {
        let args = ["flow", &kitti(0), "car6.pcd", "--frame", frame, "-o", "out.npy"];
        assert_clean_failure(dir.path(), &args, "out.npy", "car6.pcd", "only 0 of 10031 points are inside the region");
        let err = stderr(&halflow(&args, dir.path()));
        assert!(err.contains(&format!("read in the {frame} frame")) && err.contains("--no-region"), "{err}");
    }
    // The first file is checked first, and each is named.
    let args = ["flow", "car6.pcd", "car6.pcd", "-o", "out.npy"];
    assert_clean_failure(dir.path(), &args, "out.npy", "car6.pcd", "z -7.0..-5.4 m");
    // What the message suggests works.
    let o = halflow(&["flow", "car6.pcd", "car6.pcd", "--no-region", "-o", "out.npy"], dir.path());
    assert_ok(&o, "flow --no-region");
    let (shape, flow) = read_npy(&dir.path().join("out.npy"));
    assert_eq!(shape, [10031, 3]);
    assert_eq!(finite_rows(&flow), 10031);
}

#[test]
fn flow_output_in_missing_folder_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "nodir/out.npy"],
        "nodir",
        "nodir/out.npy",
        "does not exist",
    );
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--viz", "nodir/v.png"],
        "out.npy",
        "nodir/v.png",
        "does not exist",
    );
}

#[test]
fn flow_output_in_read_only_folder_fails_cleanly() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let ro = dir.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root (and CAP_DAC_OVERRIDE) writes anyway: nothing to test then.
    if std::fs::write(ro.join("probe"), b"").is_ok() {
        eprintln!("skipped: this user can write into a read-only folder");
        return;
    }
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "ro/out.npy"],
        "ro/out.npy",
        "ro/out.npy",
        "cannot write",
    );
    assert!(names(&ro).is_empty());
}

#[test]
fn flow_weights_not_safetensors_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("w.safetensors"), b"this is not a weights file").unwrap();
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--weights", "w.safetensors"],
        "out.npy",
        "w.safetensors",
        "safetensors",
    );
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--weights", "none.safetensors"],
        "out.npy",
        "none.safetensors",
        "no such file",
    );
}

#[test]
fn flow_unknown_output_extension_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    assert_clean_failure(dir.path(), &["flow", &kitti(0), &kitti(1), "-o", "out.txt"], "out.txt", "out.txt", ".npy, .bin, .ply");
    assert_clean_failure(
        dir.path(),
        &["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--viz", "v.jpg"],
        "v.jpg",
        "v.jpg",
        ".png",
    );
}

#[test]
fn convert_missing_checkpoint_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let o = halflow(&["convert", "nothere.ckpt", "-o", "w.safetensors"], dir.path());
    let err = stderr(&o);
    assert!(!o.status.success());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: ") && err.contains("nothere.ckpt"), "{err}");
    assert!(names(dir.path()).is_empty(), "left {:?}", names(dir.path()));
}

// ------------------------------------------------------------- flow works

#[test]
fn flow_help_has_examples() {
    let o = halflow(&["flow", "--help"], Path::new("."));
    assert_ok(&o, "flow --help");
    assert!(stdout(&o).contains("Examples"));
}

/// One pair, every output kind: .npy (+ PNG), the same again (determinism),
/// .bin, .ply and --sampled; the network's flow alone (--refine off: NaN
/// outside the region; the refined output is tests/cli_refine.rs').
#[test]
fn flow_on_kitti_pair_writes_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (pc1, pc2) = (kitti(0), kitti(1));
    let rows = read_bin_points(&pc1).len();
    assert_eq!(rows, 124668);

    let o = halflow(&["flow", &pc1, &pc2, "--refine", "off", "-o", "a.npy", "--viz", "a.png"], d);
    assert_ok(&o, "flow .npy");
    let kept = kept_count(&stderr(&o));
    let (shape, flow) = read_npy(&d.join("a.npy"));
    assert_eq!(shape, [rows as u64, 3]);
    assert_eq!(finite_rows(&flow), kept);
    assert!(kept > 2048 && kept < rows, "kept {kept}");
    // Rows are all-finite or all-NaN.
    assert!(flow.chunks_exact(3).all(|r| r.iter().all(|v| v.is_finite()) || r.iter().all(|v| v.is_nan())));
    assert_eq!(png_size(&d.join("a.png")), (1600, 1600));

    assert_ok(&halflow(&["flow", &pc1, &pc2, "--refine", "off", "-o", "b.npy"], d), "flow again");
    assert_eq!(std::fs::read(d.join("a.npy")).unwrap(), std::fs::read(d.join("b.npy")).unwrap(), "same seed, different output");

    assert_ok(&halflow(&["flow", &pc1, &pc2, "--refine", "off", "-o", "a.bin"], d), "flow .bin");
    let raw = std::fs::read(d.join("a.bin")).unwrap();
    assert_eq!(
        bytemuck::cast_slice::<u8, f32>(&raw).iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        flow.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );

    assert_ok(&halflow(&["flow", &pc1, &pc2, "--refine", "off", "-o", "a.ply"], d), "flow .ply");
    let ply = halflow::io::read_cloud(&d.join("a.ply")).unwrap();
    assert_eq!(ply.len(), kept, "the .ply holds PC1 + flow of the kept rows");

    assert_ok(&halflow(&["flow", &pc1, &pc2, "--refine", "off", "-o", "s.npy", "--sampled"], d), "flow --sampled");
    let (shape, sampled) = read_npy(&d.join("s.npy"));
    assert_eq!(shape, [2048, 6]);
    // Each sampled row is a PC1 point with the flow the dense output gave its row.
    let index: std::collections::HashMap<[u32; 3], usize> =
        read_bin_points(&pc1).iter().enumerate().map(|(i, p)| (p.map(f32::to_bits), i)).collect();
    for r in sampled.chunks_exact(6) {
        let row = index[&[r[0], r[1], r[2]].map(f32::to_bits)];
        assert_eq!(&flow[row * 3..row * 3 + 3], &r[3..6]);
    }
    let left: Vec<String> = names(d).into_iter().filter(|n| n.starts_with('.')).collect();
    assert!(left.is_empty(), "temp files left: {left:?}");
}

#[test]
fn flow_drops_non_finite_points_and_keeps_rows() {
    let dir = tempfile::tempdir().unwrap();
    let mut pts = read_bin_points(&kitti(0));
    let mut bad = 0;
    for (i, p) in pts.iter_mut().enumerate() {
        if i % 10 == 3 {
            p[0] = f32::NAN;
            bad += 1;
        } else if i % 97 == 5 {
            p[2] = f32::NEG_INFINITY;
            bad += 1;
        }
    }
    write_bin(&dir.path().join("nan.bin"), &pts);
    let o = halflow(&["flow", "nan.bin", &kitti(1), "--refine", "off", "-o", "out.npy"], dir.path());
    assert_ok(&o, "flow with NaN points");
    let err = stderr(&o);
    assert!(err.lines().any(|l| l.starts_with("warning: nan.bin") && l.contains(&format!("dropped {bad} "))), "{err}");
    let (shape, flow) = read_npy(&dir.path().join("out.npy"));
    assert_eq!(shape, [pts.len() as u64, 3], "one row per row of the file");
    assert_eq!(finite_rows(&flow), kept_count(&err));
    for (p, f) in pts.iter().zip(flow.chunks_exact(3)) {
        if !p.iter().all(|v| v.is_finite()) {
            assert!(f[0].is_nan());
        }
    }
}

#[test]
fn flow_with_fewer_points_than_the_preset_warns() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = SplitMix64::new(3);
    let mut u = |a: f32, b: f32| a + (b - a) * rng.next_f64() as f32;
    // Velodyne frame, all inside the region: x forward 2..30 m, z above the ground.
    let few: Vec<[f32; 3]> = (0..3000).map(|_| [u(2.0, 30.0), u(-10.0, 10.0), u(-1.0, 1.5)]).collect();
    write_bin(&dir.path().join("few.bin"), &few);
    let o = halflow(&["flow", "few.bin", &kitti(1), "-o", "out.npy"], dir.path());
    assert_ok(&o, "flow with 3000 points");
    let err = stderr(&o);
    assert!(err.lines().any(|l| l.starts_with("warning: few.bin") && l.contains("shortfall")), "{err}");
    let (shape, flow) = read_npy(&dir.path().join("out.npy"));
    assert_eq!(shape, [3000, 3]);
    assert_eq!(finite_rows(&flow), 3000);
}

/// A LiDAR half a metre up (the KITTI pair raised by 1.2 m): the default
/// threshold keeps its ground, and says so; `--ground-height auto` finds it.
#[test]
fn flow_notes_a_ground_the_default_threshold_misses_and_auto_finds_it() {
    let dir = tempfile::tempdir().unwrap();
    for n in [0, 1] {
        let raised: Vec<[f32; 3]> = read_bin_points(&kitti(n)).iter().map(|p| [p[0], p[1], p[2] + 1.2]).collect();
        write_bin(&dir.path().join(format!("{n}.bin")), &raised);
    }
    let o = halflow(&["flow", "0.bin", "1.bin", "-o", "out.npy"], dir.path());
    assert_ok(&o, "flow on a raised scan");
    let err = stderr(&o);
    let note = err.lines().find(|l| l.starts_with("note: 0.bin: the ground is 0.5")).unwrap_or_else(|| panic!("{err}"));
    assert!(note.contains("keeps the ground") && note.contains("--ground-height auto"), "{note}");
    let kept_default = kept_count(&err);
    let o = halflow(&["flow", "0.bin", "1.bin", "--ground-height", "auto", "-o", "out.npy"], dir.path());
    assert_ok(&o, "flow --ground-height auto");
    let err = stderr(&o);
    assert!(err.lines().any(|l| l.starts_with("ground of 0.bin at -0.5")), "{err}");
    assert!(!err.contains("note:"), "{err}");
    // About half of the kept points were ground.
    assert!(kept_count(&err) * 10 < kept_default * 6, "{} of {kept_default}", kept_count(&err));
    // KITTI itself: no note, and auto lands within 5 cm of the paper's threshold.
    let o = halflow(&["flow", &kitti(0), &kitti(1), "-o", "out.npy"], dir.path());
    assert!(!stderr(&o).contains("note:"), "{}", stderr(&o));
    let o = halflow(&["flow", &kitti(0), &kitti(1), "--ground-height", "auto", "-o", "out.npy"], dir.path());
    let line = stderr(&o).lines().find(|l| l.starts_with("ground of")).map(str::to_owned).unwrap_or_default();
    let below: f32 = line.rsplit("below ").next().unwrap().trim_end_matches(" m").parse().unwrap();
    assert!((below + 1.35).abs() <= 0.05, "{line}");
}

/// `--ground-height auto` on a scan with no ground to find: one line naming
/// the file, nothing written.
#[test]
fn flow_ground_height_auto_without_a_ground_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Points spread over every height in front of the sensor: no band holds 5 % of them.
    let mut r = halflow::rng::SplitMix64::new(5);
    let mut u = |lo: f64, hi: f64| (lo + (hi - lo) * r.next_f64()) as f32;
    let spread: Vec<[f32; 3]> = (0..20000).map(|_| [u(3.0, 25.0), u(-10.0, 10.0), u(-4.0, 3.0)]).collect();
    write_bin(&dir.path().join("air.bin"), &spread);
    let o = halflow(&["flow", "air.bin", "air.bin", "--ground-height", "auto", "-o", "out.npy"], dir.path());
    assert!(!o.status.success());
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: air.bin: the automatic ground height found no ground") && err.contains("give the height"),
        "{err}"
    );
    assert!(!dir.path().join("out.npy").exists());
}

/// CLI + convert + engine: the official graph's flow, fed as given.
#[test]
fn flow_as_given_matches_the_official_graph() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let tf = fixture("official-graph-ft3d/weights-tfnames.safetensors");
    assert_ok(&halflow(&["convert", tf.to_str().unwrap(), "-o", "w.safetensors"], d), "convert");
    let (pc1, pc2) = (fixture("official-graph-ft3d/pc1.npy"), fixture("official-graph-ft3d/pc2.npy"));
    let args = [
        "flow",
        pc1.to_str().unwrap(),
        pc2.to_str().unwrap(),
        "--as-given",
        "--frame",
        "net",
        "--no-region",
        "--weights",
        "w.safetensors",
        "-o",
        "g.npy",
    ];
    assert_ok(&halflow(&args, d), "flow --as-given");
    let (shape, flow) = read_npy(&d.join("g.npy"));
    assert_eq!(shape, [8192, 3]);
    let mut npz = npyz::npz::NpzArchive::open(fixture("official-graph-ft3d/expected.npz")).unwrap();
    let expected: Vec<f32> = npz.by_name("flow_l0").unwrap().unwrap().into_vec().unwrap();
    assert_eq!(expected.len(), 2048 * 3);
    let worst = flow[..2048 * 3].iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-4, "max |flow - expected| = {worst}");
    assert!(flow[2048 * 3..].iter().all(|v| v.is_nan()));
}

/// 10 M points (random within 30 m) as PC1: the dense interpolation must
/// scale (a grid 3-NN; brute force took minutes with several passes).
#[test]
fn flow_on_ten_million_points() {
    let dir = tempfile::tempdir().unwrap();
    let n = 10_000_000;
    let mut rng = SplitMix64::new(11);
    let rec: Vec<f32> = (0..n)
        .flat_map(|_| {
            let mut u = |a: f64, b: f64| (a + (b - a) * rng.next_f64()) as f32;
            [u(-30.0, 30.0), u(-30.0, 30.0), u(-3.0, 3.0), 0.0]
        })
        .collect();
    std::fs::write(dir.path().join("big.bin"), bytemuck::cast_slice(&rec)).unwrap();
    drop(rec);
    let o = halflow(&["flow", "big.bin", &kitti(1), "--refine", "off", "-o", "big.npy"], dir.path());
    assert_ok(&o, "flow on 10 M points");
    let (shape, flow) = read_npy(&dir.path().join("big.npy"));
    assert_eq!(shape, [n as u64, 3]);
    assert_eq!(finite_rows(&flow), kept_count(&stderr(&o)));
}

// ------------------------------------------------------- other subcommands

#[test]
fn eval_on_tiny_hplflownet_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut rng = SplitMix64::new(5);
    for (k, shift) in [[0.1f32, 0.0, 0.5], [-0.2, 0.05, 1.0]].iter().enumerate() {
        let pair = data.join(format!("{k:07}"));
        std::fs::create_dir_all(&pair).unwrap();
        let mut u = |a: f32, b: f32| a + (b - a) * rng.next_f64() as f32;
        // Network frame, in front of the camera: x left, y up, z forward.
        let pc1: Vec<[f32; 3]> = (0..9000).map(|_| [u(-10.0, 10.0), u(-1.0, 2.0), u(3.0, 30.0)]).collect();
        let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]).collect();
        write_npy(&pair.join("pc1.npy"), &pc1);
        write_npy(&pair.join("pc2.npy"), &pc2);
    }
    let o = halflow(&["eval", data.to_str().unwrap(), "--json", "m.json"], dir.path());
    assert_ok(&o, "eval");
    let table = stdout(&o);
    for col in ["EPE3D", "Acc3D", "Outliers3D", "EPE2D"] {
        assert!(table.contains(col), "{col} missing:\n{table}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("m.json")).unwrap()).unwrap();
    assert_eq!(json["pairs"], 2, "{json}");
    assert_eq!(json["per_pair"].as_array().map(Vec::len), Some(2), "{json}");
    let epe = json["mean"]["epe3d"].as_f64().unwrap_or_else(|| panic!("no mean EPE3D: {json}"));
    assert!(epe.is_finite() && epe >= 0.0, "{json}");
}

#[test]
fn info_lists_an_adapter() {
    let o = halflow(&["info"], Path::new("."));
    assert_ok(&o, "info");
    let out = stdout(&o);
    let n: usize = out
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("adapters ("))
        .and_then(|l| l.strip_suffix("):"))
        .unwrap()
        .parse()
        .unwrap();
    assert!(n >= 1, "{out}");
    assert!(out.contains("chosen: "), "{out}");
}

#[test]
fn eval_reads_simulator_output() {
    // Both layouts `halflow simulate` writes: flying-objects pairs (HPLFlowNet
    // folders) and a street sequence (velodyne/ + flow/).
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&halflow(&["simulate", "fly", "--mode", "flying", "--frames", "2", "--seed", "3", "-q"], d), "simulate flying");
    assert_ok(&halflow(&["simulate", "street", "--frames", "3", "--seed", "3", "--columns", "500", "-q"], d), "simulate street");
    for (data, protocol, pairs) in [("fly", "ft3d", 2), ("street", "kitti", 2)] {
        let o = halflow(&["eval", data, "--protocol", protocol, "--json", "m.json"], d);
        assert_ok(&o, "eval on simulator output");
        assert!(stdout(&o).contains("EPE3D"), "{}", stdout(&o));
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("m.json")).unwrap()).unwrap();
        assert_eq!(json["pairs"], pairs, "{data}: {json}");
        assert!(json["mean"]["epe3d"].as_f64().unwrap().is_finite());
    }
}

#[test]
fn eval_kitti_odometry_scores_ego_motion_with_baselines() {
    // data/kitti-00: scans + poses.txt + calib.txt, ground truth from the ego-motion.
    let dir = tempfile::tempdir().unwrap();
    let data = format!("{}/data/kitti-00", env!("CARGO_MANIFEST_DIR"));
    let o = halflow(&["eval", &data, "--baselines", "--limit", "1", "--json", "m.json"], dir.path());
    assert_ok(&o, "eval on KITTI odometry");
    let out = stdout(&o);
    for want in ["ego-motion", "medEPE3D", "baseline: zero flow", "baseline: mean GT translation"] {
        assert!(out.contains(want), "{want:?} missing:\n{out}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("m.json")).unwrap()).unwrap();
    assert_eq!((json["pairs"].as_u64(), json["ground_truth"].as_str()), (Some(1), Some("ego_motion")), "{json}");
    assert_eq!(json["protocol"]["min_depth"], 0.0, "the kitti protocol is the default: {json}");
    assert_eq!(json["protocol"]["ground_y"], -1.35, "{json}");
    let median =
        |key: &str| json["baselines"][key]["mean"]["epe3d_median"].as_f64().unwrap_or_else(|| panic!("no {key}: {json}"));
    // Zero flow's error is the ego-motion (~0.86 m a frame), a property of the data.
    let (zero, shift) = (median("zero"), median("mean_gt_translation"));
    assert!((0.7..1.0).contains(&zero), "zero-flow median {zero}");
    assert!(shift < 0.2 * zero, "one-translation median {shift} vs zero {zero}");
    // The built-in weights are trained: far better than zero flow on real scans
    // (untrained synthetic weights score ~0.65 of zero flow here).
    let ours = json["mean"]["epe3d_median"].as_f64().unwrap();
    assert!(ours < 0.5 * zero, "default weights' median EPE3D {ours} vs zero flow {zero}");
    assert!(json["per_pair"][0]["metrics"]["epe3d_median"].as_f64().unwrap().is_finite(), "{json}");
    assert_eq!(json["baselines"]["zero"]["mean"]["n"], json["mean"]["n"], "baselines are scored on the network's points");
}

#[test]
fn bench_reports_pair_time_memory_and_stages() {
    let o = halflow(&["bench", "--iters", "1"], Path::new("."));
    assert_ok(&o, "bench");
    let out = stdout(&o);
    for want in ["per pair     median", "MB intermediates", "sa1.layer0", "flow_embedding_2", "kernel (wall time", "matmul"] {
        assert!(out.contains(want), "bench output lacks {want:?}:\n{out}");
    }
}

// ------------------------------------------------------------ measurement

fn stats(mut v: Vec<f32>) -> String {
    v.sort_by(f32::total_cmp);
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    format!("n {}, mean {mean:.4} m, median {:.4} m, p95 {:.4} m", v.len(), at(0.5), at(0.95))
}

/// The error dense-flow interpolation adds, against the network's own flow:
/// two passes with different seeds over the KITTI pair; on rows pass B fed
/// to the network but pass A did not, B's flow vs A's 3-NN interpolation;
/// on rows both fed, A vs B (the sampling noise floor), with the default
/// (trained) weights and the official fixture's synthetic ones.
/// `cargo test --test cli -- --ignored --nocapture interpolation_error`
#[test]
#[ignore]
fn interpolation_error_against_the_network() {
    use halflow::io::Frame;
    use halflow::scan_flow::Region;
    use halflow::{Engine, EngineOptions};
    let load = |n| {
        let mut p = read_bin_points(&kitti(n));
        Frame::Velodyne.convert_all(Frame::Net, &mut p);
        p.into_iter().filter(|p| Region::LIDAR.keeps(*p)).collect::<Vec<_>>()
    };
    let (pc1, pc2) = (load(0), load(1));
    let official = halflow::weights::convert_checkpoint(&fixture("official-graph-ft3d/weights-tfnames.safetensors")).unwrap();
    for (name, weights) in [("default (trained)", halflow::default_weights()), ("official-graph fixture (synthetic)", official)] {
        println!("weights: {name}");
        measure_interpolation(&Engine::new(&weights, &EngineOptions::default()).unwrap(), &pc1, &pc2);
    }
}

fn measure_interpolation(engine: &halflow::Engine, pc1: &[[f32; 3]], pc2: &[[f32; 3]]) {
    use halflow::scan_flow::{interpolate3, Nearest3};
    use halflow::{FlowOptions, Sampling};
    let run = |seed| engine.flow(pc1, pc2, &FlowOptions { sampling: Sampling::Random { seed }, all_levels: false }).unwrap();
    let (a, b) = (run(0), run(1));
    let by_row = |r: &halflow::FlowResult| -> std::collections::HashMap<usize, [f32; 3]> {
        r.pc1_rows.iter().copied().zip(r.flow.iter().copied()).collect()
    };
    let (fa, fb) = (by_row(&a), by_row(&b));
    let sources: Vec<([f32; 3], [f32; 3])> = a.points.iter().copied().zip(a.flow.iter().copied()).collect();
    let norm = |d: [f32; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let diff = |x: [f32; 3], y: [f32; 3]| norm([x[0] - y[0], x[1] - y[1], x[2] - y[2]]);
    let mut interp = Vec::new();
    let mut noise = Vec::new();
    for (row, f) in &fb {
        match fa.get(row) {
            Some(g) => noise.push(diff(*f, *g)),
            None => interp.push(diff(*f, interpolate3(&sources, pc1[*row]))),
        }
    }
    println!(
        "{} PC1 points in the region; flow magnitude (pass B): {}",
        pc1.len(),
        stats(b.flow.iter().map(|f| norm(*f)).collect())
    );
    println!("interpolated (A, 3-NN) vs network (B), rows only B saw: {}", stats(interp));
    println!("network A vs network B, rows both saw (noise floor): {}", stats(noise));

    let t = std::time::Instant::now();
    let brute: Vec<[f32; 3]> = pc1.iter().map(|q| interpolate3(&sources, *q)).collect();
    let t_brute = t.elapsed();
    let t = std::time::Instant::now();
    let grid = Nearest3::new(&sources);
    let fast: Vec<[f32; 3]> = pc1.iter().map(|q| grid.interpolate(*q)).collect();
    println!(
        "3-NN over {} queries, {} sources, one thread: brute force {t_brute:.2?}, grid {:.2?}",
        pc1.len(),
        sources.len(),
        t.elapsed()
    );
    assert_eq!(brute, fast);
}
