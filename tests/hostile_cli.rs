//! The hostile-input audit's CLI causes, one test each: an output that is an input (by path,
//! symlink or hard link), a folder, or in a missing folder; `--resume` on a
//! file it cannot extend; `eval --limit 0`; a symlink loop in a dataset; an
//! oversized `--preset`; NaN poses. Each refusal: exit code 1, one `error:`
//! line naming the file, no file added or removed, inputs unchanged.

use std::collections::BTreeMap;
use std::path::Path;

mod cli_support;
use cli_support::*;

/// Checksums of every file under `dir` (recursively, links not followed).
fn checksums(dir: &Path) -> BTreeMap<String, u32> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let kind = std::fs::symlink_metadata(&p).unwrap().file_type();
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            if kind.is_dir() {
                stack.push(p);
            } else if kind.is_symlink() {
                out.insert(name, crc32c::crc32c(std::fs::read_link(&p).unwrap().to_string_lossy().as_bytes()));
            } else {
                out.insert(name, crc32c::crc32c(&std::fs::read(&p).unwrap()));
            }
        }
    }
    out
}

/// Runs `halflow ARGS` in `dir`: exit code 1, one line `error: ...` naming
/// `names` and containing `cause`, and every file under `dir` (inputs,
/// outputs that were inputs) byte for byte as before, none added or removed.
fn assert_refused(dir: &Path, args: &[&str], names: &str, cause: &str) {
    let before = checksums(dir);
    let o = halflow(args, dir);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{args:?}: exit {:?}:\n{err}", o.status);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one stderr line, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{args:?}: {err}");
    assert!(lines[0].contains(names), "{args:?}: does not name {names}: {err}");
    assert!(lines[0].to_lowercase().contains(&cause.to_lowercase()), "{args:?}: cause {cause:?} missing: {err}");
    assert_eq!(checksums(dir), before, "{args:?}: files changed, appeared or vanished");
}

/// A small KITTI-format scan (x, y, z, reflectance), different per `seed`.
fn write_scan(path: &Path, seed: u64) {
    let mut rng = halflow::rng::SplitMix64::new(seed);
    let rec: Vec<f32> = (0..400 * 4).map(|_| rng.next_f64() as f32 * 20.0 - 10.0).collect();
    std::fs::write(path, bytemuck::cast_slice(&rec)).unwrap();
}

fn identity_line() -> &'static str {
    "1 0 0 0 0 1 0 0 0 0 1 0\n"
}

/// `seq/000000.bin` .. `seq/00000{n-1}.bin`.
fn write_sequence(dir: &Path, n: u64) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        write_scan(&dir.join(format!("{k:06}.bin")), k);
    }
}

/// `ds/p0/pc1.npy`, `pc2.npy`: one HPLFlowNet-style pair (network frame).
fn write_hpl_pair(pair: &Path) {
    std::fs::create_dir_all(pair).unwrap();
    let mut rng = halflow::rng::SplitMix64::new(3);
    let pc1: Vec<[f32; 3]> = (0..300)
        .map(|_| [rng.next_f64() as f32 * 8.0 - 4.0, rng.next_f64() as f32, 3.0 + rng.next_f64() as f32 * 20.0])
        .collect();
    let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0] + 0.1, p[1], p[2] + 0.5]).collect();
    halflow::io::write_npy_f32(&pair.join("pc1.npy"), &pc1).unwrap();
    halflow::io::write_npy_f32(&pair.join("pc2.npy"), &pc2).unwrap();
}

#[test]
fn flow_output_equal_to_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scan(&d.join("a.bin"), 1);
    write_scan(&d.join("b.bin"), 2);
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "a.bin"], "a.bin", "is the input a.bin");
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "b.bin"], "b.bin", "is the input b.bin");
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "./b.bin"], "b.bin", "is the input b.bin");
}

#[test]
fn flow_output_linked_to_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scan(&d.join("a.bin"), 1);
    write_scan(&d.join("b.bin"), 2);
    std::os::unix::fs::symlink("a.bin", d.join("soft.bin")).unwrap();
    std::fs::hard_link(d.join("b.bin"), d.join("hard.bin")).unwrap();
    std::os::unix::fs::symlink("a.bin", d.join("view.png")).unwrap();
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "soft.bin"], "soft.bin", "is the input a.bin");
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "hard.bin"], "hard.bin", "is the input b.bin");
    // The input named through the link, the output the real file.
    assert_refused(d, &["flow", "soft.bin", "b.bin", "-o", "a.bin"], "a.bin", "is the input soft.bin");
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "new.npy", "--viz", "view.png"], "view.png", "is the input a.bin");
}

#[test]
fn odometry_output_equal_to_a_scan_or_the_ground_truth_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sequence(&d.join("seq"), 4);
    std::fs::write(d.join("gt.txt"), identity_line().repeat(4)).unwrap();
    assert_refused(d, &["odometry", "seq", "-o", "seq/000002.bin"], "seq/000002.bin", "is the input");
    assert_refused(d, &["odometry", "seq", "--plot", "seq/000000.bin"], "seq/000000.bin", "is the input");
    assert_refused(d, &["odometry", "seq", "--gt", "gt.txt", "-o", "gt.txt"], "gt.txt", "is the input gt.txt");
    // The second solver's file (<stem>-<solver>.txt) is an output too.
    std::fs::write(d.join("ours-plain.txt"), identity_line().repeat(4)).unwrap();
    let args = ["odometry", "seq", "--gt", "ours-plain.txt", "--solver", "cauchy,plain", "-o", "ours.txt"];
    assert_refused(d, &args, "ours-plain.txt", "is the input ours-plain.txt");
    assert_refused(d, &["odometry", "seq", "-o", "p.txt", "--plot", "p.txt"], "p.txt", "also the output");
}

#[test]
fn convert_output_equal_to_its_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::copy(fixture("halflow-official.ckpt.index"), d.join("model.ckpt.index")).unwrap();
    std::fs::write(d.join("model.ckpt.data-00000-of-00001"), b"not really the data").unwrap();
    std::fs::write(d.join("tf.safetensors"), b"refused before it is read").unwrap();
    let index = "model.ckpt.index";
    assert_refused(d, &["convert", index, "-o", index], index, "is the input");
    assert_refused(d, &["convert", "model.ckpt", "-o", index], index, "is the input");
    let data = "model.ckpt.data-00000-of-00001";
    assert_refused(d, &["convert", "model.ckpt", "-o", data], data, "is the input");
    assert_refused(d, &["convert", "tf.safetensors", "-o", "tf.safetensors"], "tf.safetensors", "is the input");
}

#[test]
fn score_poses_json_equal_to_a_pose_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("est.txt"), identity_line().repeat(5)).unwrap();
    std::fs::write(d.join("gt.txt"), identity_line().repeat(5)).unwrap();
    std::fs::hard_link(d.join("gt.txt"), d.join("gt-link.json")).unwrap();
    assert_refused(d, &["score-poses", "est.txt", "--gt", "gt.txt", "--json", "est.txt"], "est.txt", "is the input est.txt");
    assert_refused(d, &["score-poses", "est.txt", "--gt", "gt.txt", "--json", "gt-link.json"], "gt-link.json", "input gt.txt");
}

#[test]
fn eval_json_equal_to_a_dataset_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_hpl_pair(&d.join("ds/p0"));
    assert_refused(d, &["eval", "ds", "--json", "ds/p0/pc1.npy"], "ds/p0/pc1.npy", "is the input");
    assert_refused(d, &["eval", "ds", "--json", "ds/p0"], "ds/p0", "is a folder");
    assert_refused(d, &["eval", "ds", "--json", "ds"], "ds", "is a folder");
    // A KITTI odometry sequence also reads poses.txt and calib.txt.
    write_sequence(&d.join("kitti"), 3);
    std::fs::write(d.join("kitti/poses.txt"), identity_line().repeat(3)).unwrap();
    std::fs::write(d.join("kitti/calib.txt"), format!("Tr: {}", identity_line())).unwrap();
    assert_refused(d, &["eval", "kitti", "--json", "kitti/poses.txt"], "kitti/poses.txt", "is the input");
}

#[test]
fn output_that_is_a_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scan(&d.join("a.bin"), 1);
    write_scan(&d.join("b.bin"), 2);
    write_sequence(&d.join("seq"), 3);
    std::fs::create_dir(d.join("out.npy")).unwrap();
    std::fs::write(d.join("est.txt"), identity_line().repeat(5)).unwrap();
    assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "out.npy"], "out.npy", "is a folder");
    assert_refused(d, &["odometry", "seq", "-o", "out.npy"], "out.npy", "is a folder");
    assert_refused(d, &["score-poses", "est.txt", "--gt", "est.txt", "--json", "out.npy"], "out.npy", "is a folder");
    assert_refused(d, &["convert", "a.bin", "-o", "out.npy"], "out.npy", "is a folder");
    // simulate writes a folder: an existing file there is refused.
    assert_refused(d, &["simulate", "est.txt", "--frames", "2"], "est.txt", "not a directory");
}

#[test]
fn output_in_a_missing_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sequence(&d.join("seq"), 3);
    write_hpl_pair(&d.join("ds/p0"));
    std::fs::write(d.join("est.txt"), identity_line().repeat(5)).unwrap();
    let cause = "folder does not exist";
    assert_refused(d, &["odometry", "seq", "-o", "nodir/poses.txt"], "nodir/poses.txt", cause);
    assert_refused(d, &["odometry", "seq", "--plot", "nodir/t.png"], "nodir/t.png", cause);
    assert_refused(d, &["score-poses", "est.txt", "--gt", "est.txt", "--json", "nodir/s.json"], "nodir/s.json", cause);
    assert_refused(d, &["convert", "est.txt", "-o", "nodir/w.safetensors"], "nodir/w.safetensors", cause);
    assert_refused(d, &["eval", "ds", "--json", "nodir/m.json"], "nodir/m.json", cause);
    // A file where the folder should be.
    assert_refused(d, &["eval", "ds", "--json", "est.txt/m.json"], "est.txt/m.json", cause);
}

#[test]
fn resume_refuses_a_pose_file_it_cannot_extend() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sequence(&d.join("seq"), 4);
    let resume = |out: &'static str| ["odometry", "seq", "--resume", "-o", out];
    std::fs::write(d.join("garbage.txt"), format!("{}{}oops 1 2\n", identity_line(), identity_line())).unwrap();
    assert_refused(d, &resume("garbage.txt"), "garbage.txt", "cannot resume: line 3");
    std::fs::write(d.join("long.txt"), identity_line().repeat(5)).unwrap();
    assert_refused(d, &resume("long.txt"), "long.txt", "cannot resume: line 5");
    std::fs::write(d.join("moved.txt"), "1 0 0 5 0 1 0 0 0 0 1 0\n").unwrap();
    assert_refused(d, &resume("moved.txt"), "moved.txt", "line 1: the first pose is not the identity");
    std::fs::write(d.join("nan.txt"), format!("{}1 0 0 nan 0 1 0 0 0 0 1 0\n", identity_line())).unwrap();
    assert_refused(d, &resume("nan.txt"), "nan.txt", "line 2");
    std::fs::write(d.join("empty.txt"), "").unwrap();
    assert_refused(d, &resume("empty.txt"), "empty.txt", "cannot resume");
}

#[test]
fn eval_limit_zero_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_hpl_pair(&d.join("ds/p0"));
    assert_refused(d, &["eval", "ds", "--limit", "0", "--json", "m.json"], "--limit 0", "at least 1");
}

#[test]
fn oversized_preset_names_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scan(&d.join("a.bin"), 1);
    write_scan(&d.join("b.bin"), 2);
    write_sequence(&d.join("seq"), 3);
    write_hpl_pair(&d.join("ds/p0"));
    assert_refused(d, &["flow", "a.bin", "b.bin", "--preset", "40000", "-o", "f.npy"], "--preset 40000", "at most 32768");
    let huge = "18446744073709551612";
    assert_refused(d, &["flow", "a.bin", "b.bin", "--preset", huge, "-o", "f.npy"], huge, "at most 32768");
    assert_refused(d, &["odometry", "seq", "--preset", "1000000"], "--preset 1000000", "at most 32768");
    assert_refused(d, &["eval", "ds", "--preset", "65536"], "--preset 65536", "at most 32768");
    assert_refused(d, &["bench", "--preset", "65536"], "--preset 65536", "at most 32768");
}

#[test]
fn score_poses_with_nan_poses_fails() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("gt.txt"), identity_line().repeat(4)).unwrap();
    std::fs::write(d.join("est.txt"), format!("{}1 0 0 NaN 0 1 0 0 0 0 1 0\n{}", identity_line(), identity_line().repeat(2)))
        .unwrap();
    let before = checksums(d);
    let o = halflow(&["score-poses", "est.txt", "--gt", "gt.txt", "--json", "s.json"], d);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: est.txt") && (err.contains("NaN") || err.contains("finite")), "{err}");
    assert_eq!(checksums(d), before, "s.json left behind or inputs changed");
}

#[test]
fn eval_dataset_with_symlink_loops_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_hpl_pair(&d.join("ds/p0"));
    // Two links back to the root in every folder: 2^depth paths without the
    // visited set, until the kernel's 40-link limit.
    for at in ["ds", "ds/p0", "ds/sub"] {
        std::fs::create_dir_all(d.join(at)).unwrap();
        for name in ["loop1", "loop2"] {
            std::os::unix::fs::symlink(d.join("ds"), d.join(at).join(name)).unwrap();
        }
    }
    let o = halflow(&["eval", "ds", "--preset", "4096", "--json", "m.json"], d);
    assert_ok(&o, "eval on a dataset with symlink loops");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("m.json")).unwrap()).unwrap();
    assert_eq!(json["pairs"], 1, "{json}");
}

#[test]
fn flow_refuses_a_device_a_folder_or_a_link_loop_as_a_scan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scan(&d.join("b.bin"), 2);
    // A scan name linked to /dev/zero used to be read to the 2 GiB cap first.
    if Path::new("/dev/zero").exists() {
        std::os::unix::fs::symlink("/dev/zero", d.join("a.bin")).unwrap();
        assert_refused(d, &["flow", "a.bin", "b.bin", "-o", "f.npy"], "a.bin", "is a character device, not a file");
        assert_refused(d, &["flow", "b.bin", "a.bin", "-o", "f.npy"], "a.bin", "is a character device, not a file");
    }
    std::fs::create_dir(d.join("c.bin")).unwrap();
    assert_refused(d, &["flow", "c.bin", "b.bin", "-o", "f.npy"], "c.bin", "is a folder, not a file");
    std::os::unix::fs::symlink("loop2.bin", d.join("loop.bin")).unwrap();
    std::os::unix::fs::symlink("loop.bin", d.join("loop2.bin")).unwrap();
    assert_refused(d, &["flow", "loop.bin", "b.bin", "-o", "f.npy"], "loop.bin", "symbolic links");
    // In a sequence: refused by the check of every scan, before any pose is written.
    write_sequence(&d.join("seq"), 3);
    if Path::new("/dev/zero").exists() {
        std::os::unix::fs::symlink("/dev/zero", d.join("seq/000003.bin")).unwrap();
        assert_refused(d, &["odometry", "seq", "-o", "p.txt"], "seq/000003.bin", "is a character device");
    }
}

/// `seq/` of 4 scans and ground truths that read fine but cannot score it.
#[test]
fn odometry_refuses_an_unscorable_ground_truth_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sequence(&d.join("seq"), 4);
    let step = |k: usize| format!("1 0 0 {} 0 1 0 0 0 0 1 0\n", 0.7 * k as f64);
    let cases: [(&str, String, &str); 6] = [
        ("still.txt", identity_line().repeat(4), "cannot be scored (path 0.000 m long)"),
        ("far.txt", format!("{}{}1 0 0 1e30 0 1 0 0 0 0 1 0\n{}", step(0), step(1), step(3)), "pose 3: a translation of 1e30 m"),
        ("short.txt", (0..3).map(step).collect(), "3 poses for 4 scans"),
        ("long.txt", (0..5).map(step).collect(), "5 poses for 4 scans"),
        ("sheared.txt", format!("{}{}1 0.1 0 1.4 0 1 0 0 0 0 1 0\n{}", step(0), step(1), step(3)), "not a rigid transform"),
        ("nan.txt", format!("{}{}1 0 0 nan 0 1 0 0 0 0 1 0\n{}", step(0), step(1), step(3)), "not a finite number"),
    ];
    for (name, text, cause) in &cases {
        std::fs::write(d.join(name), text).unwrap();
        // Nothing written: no poses.txt, no plot.
        assert_refused(d, &["odometry", "seq", "--gt", name, "--plot", "t.png"], name, cause);
    }
    if Path::new("/dev/zero").exists() {
        std::os::unix::fs::symlink("/dev/zero", d.join("zero.txt")).unwrap();
        assert_refused(d, &["odometry", "seq", "--gt", "zero.txt"], "zero.txt", "is a character device");
    }
    std::fs::create_dir(d.join("gt-folder")).unwrap();
    assert_refused(d, &["odometry", "seq", "--gt", "gt-folder"], "gt-folder", "is a folder");
}

#[test]
fn odometry_keeps_its_poses_when_scoring_fails_after_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_sequence(&d.join("seq"), 4);
    let gt: String = (0..4).map(|k| format!("1 0 0 {} 0 1 0 0 0 0 1 0\n", 0.7 * k as f64)).collect();
    std::fs::write(d.join("gt.txt"), gt).unwrap();
    // Resumed from a (finite, rigid) pose 1e300 m away: the run is fine, the
    // metric's errors overflow. The poses stay, one warning says why, exit 0.
    std::fs::write(d.join("poses.txt"), format!("{}1 0 0 1e300 0 1 0 0 0 0 1 0\n", identity_line())).unwrap();
    let args = ["odometry", "seq", "--gt", "gt.txt", "--resume", "--no-region", "--preset", "4096", "-o", "poses.txt"];
    let o = halflow(&args, d);
    assert_ok(&o, "odometry whose scoring fails");
    let err = stderr(&o);
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning: ")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].contains("poses.txt kept, not scored against gt.txt"), "{err}");
    assert!(!err.lines().any(|l| l.starts_with("error:")), "{err}");
    assert_eq!(std::fs::read_to_string(d.join("poses.txt")).unwrap().lines().count(), 4);
}
