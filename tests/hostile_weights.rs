//! Hostile weights, checkpoints, poses and calibration through the binary:
//! each cause gives exit code 1 and one `error:` line naming the file and the
//! cause (the tensor, the line), leaves no output behind and does not change
//! its inputs (checked by checksum).

use std::path::{Path, PathBuf};

use halflow::weights::{standard_metadata, Weights};

mod cli_support;
use cli_support::*;

/// The repo's KITTI scans `data/kitti-00/00000N.bin`.
fn kitti(n: u32) -> String {
    format!("{}/data/kitti-00/{n:06}.bin", env!("CARGO_MANIFEST_DIR"))
}

fn checksums(files: &[PathBuf]) -> Vec<(u64, u32)> {
    files.iter().map(|f| std::fs::read(f).unwrap()).map(|b| (b.len() as u64, crc32c::crc32c(&b))).collect()
}

/// Runs `halflow ARGS` in `dir`: exit code 1, one `error:` line naming
/// `names` and containing every `causes` item, `output` not written, no file
/// appearing in `dir`, and `inputs` byte-identical before and after.
fn fails_cleanly(dir: &Path, args: &[&str], output: &str, names: &str, causes: &[&str], inputs: &[PathBuf]) -> String {
    let (before, sums) = (cli_support::names(dir), checksums(inputs));
    let o = halflow(args, dir);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{args:?}:\n{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one stderr line, got:\n{err}");
    assert!(lines[0].starts_with("error: ") && lines[0].contains(names), "{args:?}: does not name {names}: {err}");
    for cause in causes {
        assert!(lines[0].contains(cause), "{args:?}: cause {cause:?} missing: {err}");
    }
    assert!(!dir.join(output).exists(), "{args:?}: left {output} behind");
    assert_eq!(cli_support::names(dir), before, "{args:?}: files appeared or vanished");
    assert_eq!(checksums(inputs), sums, "{args:?}: an input changed");
    lines[0].to_string()
}

/// Byte offset of tensor `name`'s data in a safetensors file.
fn data_offset(bytes: &[u8], name: &str) -> usize {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    8 + n + header[name]["data_offsets"][0].as_u64().unwrap() as usize
}

/// Valid weights with `value` written at element `at` of tensor `name`.
fn poisoned_weights(path: &Path, name: &str, at: usize, value: f32) {
    Weights::random(1).save(path, &standard_metadata("test")).unwrap();
    let mut bytes = std::fs::read(path).unwrap();
    let o = data_offset(&bytes, name) + 4 * at;
    bytes[o..o + 4].copy_from_slice(&value.to_le_bytes());
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn flow_with_a_nan_weight_names_the_file_and_tensor() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("nan.safetensors");
    poisoned_weights(&w, "flow3.bias", 2, f32::NAN);
    let args = ["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--weights", "nan.safetensors"];
    let inputs = [w.clone(), kitti(0).into(), kitti(1).into()];
    fails_cleanly(
        dir.path(),
        &args,
        "out.npy",
        "nan.safetensors",
        &["tensor flow3.bias", "NaN at index 2", "not finite"],
        &inputs,
    );
}

#[test]
fn flow_with_all_inf_weights_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("inf.safetensors");
    Weights::random(1).save(&w, &standard_metadata("test")).unwrap();
    let mut bytes = std::fs::read(&w).unwrap();
    let start = data_offset(&bytes, "fa_layer4.conv_0.bias"); // the first tensor in the file
    for v in bytes[start..].chunks_exact_mut(4) {
        v.copy_from_slice(&f32::INFINITY.to_le_bytes());
    }
    std::fs::write(&w, bytes).unwrap();
    let args = ["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--weights", "inf.safetensors"];
    let line = fails_cleanly(
        dir.path(),
        &args,
        "out.npy",
        "inf.safetensors",
        &["value inf at index 0", "not finite"],
        std::slice::from_ref(&w),
    );
    // The first tensor in name order is named, the same on every run.
    assert!(line.contains("tensor fa_layer4.conv_0.bias:"), "{line}");
}

#[test]
fn convert_tf_safetensors_with_a_nan_names_the_variable() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("tf.safetensors");
    let mut bytes = std::fs::read(fixture("official-graph-ft3d/weights-tfnames.safetensors")).unwrap();
    let o = data_offset(&bytes, "fc1/weights") + 4 * 7;
    bytes[o..o + 4].copy_from_slice(&f32::NEG_INFINITY.to_le_bytes());
    std::fs::write(&w, bytes).unwrap();
    let args = ["convert", "tf.safetensors", "-o", "out.safetensors"];
    fails_cleanly(
        dir.path(),
        &args,
        "out.safetensors",
        "tf.safetensors",
        &["variable fc1/weights", "-inf at index 7"],
        std::slice::from_ref(&w),
    );
}

fn real_index() -> Vec<u8> {
    std::fs::read(fixture("halflow-official.ckpt.index")).unwrap()
}

/// End of the last tensor of the real index (the data file's length).
fn real_data_len() -> u64 {
    let index = halflow::weights::tf_bundle::parse_index(&real_index(), "i").unwrap();
    index.entries.iter().map(|e| e.offset + e.size).max().unwrap()
}

/// `dir/model.ckpt.index` (from `index`) and a zero data shard of `data_len` bytes.
fn bundle(dir: &Path, index: &[u8], data_len: u64) -> Vec<PathBuf> {
    let paths = vec![dir.join("model.ckpt.index"), dir.join("model.ckpt.data-00000-of-00001")];
    std::fs::write(&paths[0], index).unwrap();
    std::fs::File::create(&paths[1]).unwrap().set_len(data_len).unwrap();
    paths
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

#[test]
fn convert_a_truncated_index_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let index = real_index();
    let inputs = bundle(dir.path(), &index[..index.len() / 2], real_data_len());
    let args = ["convert", "model.ckpt", "-o", "out.safetensors"];
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.index", &["bad table magic"], &inputs);
    let inputs = bundle(dir.path(), &index[..20], real_data_len());
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.index", &["too short for a table"], &inputs);
}

#[test]
fn convert_an_index_whose_block_lies_past_its_end_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let mut index = real_index();
    // Footer: metaindex handle, index handle, padding to 40 bytes, magic.
    let footer_at = index.len() - 48;
    let mut footer = vec![];
    for v in [0, 0, index.len() as u64 + 1000, 64] {
        put_varint(&mut footer, v);
    }
    footer.resize(40, 0);
    index[footer_at..footer_at + 40].copy_from_slice(&footer);
    let inputs = bundle(dir.path(), &index, real_data_len());
    let args = ["convert", "model.ckpt.index", "-o", "out.safetensors"];
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.index", &["runs past the end of the file"], &inputs);
    // A block handle whose offset + size wraps a u64.
    let mut footer = vec![];
    for v in [0, 0, u64::MAX - 2, 10] {
        put_varint(&mut footer, v);
    }
    footer.resize(40, 0);
    index[footer_at..footer_at + 40].copy_from_slice(&footer);
    let inputs = bundle(dir.path(), &index, real_data_len());
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.index", &["runs past the end of the file"], &inputs);
}

#[test]
fn convert_a_truncated_data_shard_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    // Cut inside the first tensor read (zero data would fail its CRC otherwise).
    let index = halflow::weights::tf_bundle::parse_index(&real_index(), "i").unwrap();
    let first = index.entries.iter().find(|e| e.name == "fa_layer4/conv_0/biases").unwrap();
    let inputs = bundle(dir.path(), &real_index(), first.offset + first.size - 1);
    let args = ["convert", "model.ckpt", "-o", "out.safetensors"];
    let cause = ["tensor ", "(truncated?)"];
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.data-00000-of-00001", &cause, &inputs);
}

#[test]
fn convert_a_data_shard_with_a_crc_mismatch_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = bundle(dir.path(), &real_index(), real_data_len());
    let args = ["convert", "model.ckpt", "-o", "out.safetensors"];
    let cause = ["tensor fa_layer4/conv_0/biases", "crc32c mismatch"];
    fails_cleanly(dir.path(), &args, "out.safetensors", "model.ckpt.data-00000-of-00001", &cause, &inputs);
}

/// The fixture's KITTI poses with line `line` (1-based) changed by `edit`.
fn edited_poses(path: &Path, line: usize, edit: impl Fn(&mut Vec<String>)) {
    let text = std::fs::read_to_string(fixture("kitti-odometry-00/poses.txt")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut words: Vec<String> = lines[line - 1].split_whitespace().map(str::to_string).collect();
    edit(&mut words);
    lines[line - 1] = words.join(" ");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn score_poses_with_a_nan_pose_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let (est, gt) = (dir.path().join("est.txt"), fixture("kitti-odometry-00/poses.txt"));
    edited_poses(&est, 3, |w| w[7] = "nan".into());
    let args = ["score-poses", "est.txt", "--gt", gt.to_str().unwrap(), "--json", "score.json"];
    fails_cleanly(
        dir.path(),
        &args,
        "score.json",
        "est.txt",
        &["line 3:", "\"nan\" is not a finite number"],
        &[est.clone(), gt.clone()],
    );
    // The ground truth is checked the same way.
    let bad_gt = dir.path().join("gt.txt");
    edited_poses(&bad_gt, 2, |w| w[0] = "inf".into());
    let args = ["score-poses", gt.to_str().unwrap(), "--gt", "gt.txt", "--json", "score.json"];
    fails_cleanly(
        dir.path(),
        &args,
        "score.json",
        "gt.txt",
        &["line 2:", "\"inf\" is not a finite number"],
        &[bad_gt, gt.clone()],
    );
}

#[test]
fn score_poses_with_a_non_rotation_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let (est, gt) = (dir.path().join("est.txt"), fixture("kitti-odometry-00/poses.txt"));
    // Scale the rotation by 1.01: orthogonal axes, but not a rigid motion.
    edited_poses(&est, 4, |w| {
        for i in [0, 1, 2, 4, 5, 6, 8, 9, 10] {
            w[i] = format!("{:e}", w[i].parse::<f64>().unwrap() * 1.01);
        }
    });
    let args = ["score-poses", "est.txt", "--gt", gt.to_str().unwrap(), "--json", "score.json"];
    let line = fails_cleanly(dir.path(), &args, "score.json", "est.txt", &["line 4: not a rigid transform"], &[est, gt.clone()]);
    assert!(line.contains("tolerance 1e-4"), "{line}");
}

#[test]
fn odometry_with_a_non_rigid_calibration_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let seq = fixture("kitti-odometry-00");
    let calib = dir.path().join("calib.txt");
    let text = std::fs::read_to_string(seq.join("calib.txt")).unwrap();
    // A reflection (x negated) in Tr, line 5 of KITTI's calib.txt.
    let bad: Vec<String> = text
        .lines()
        .map(|l| match l.strip_prefix("Tr: ") {
            Some(rest) => {
                let mut w: Vec<String> = rest.split_whitespace().map(str::to_string).collect();
                for i in [0, 4, 8] {
                    w[i] = format!("{:e}", -w[i].parse::<f64>().unwrap());
                }
                format!("Tr: {}", w.join(" "))
            }
            None => l.to_string(),
        })
        .collect();
    std::fs::write(&calib, bad.join("\n") + "\n").unwrap();
    let args = ["odometry", seq.to_str().unwrap(), "--calib", "calib.txt", "-o", "poses.txt"];
    fails_cleanly(dir.path(), &args, "poses.txt", "calib.txt", &["line 5: Tr is not a rigid transform", "det R = -1"], &[calib]);
}

#[test]
fn real_kitti_and_simulated_poses_and_calibration_pass_the_checks() {
    let seq = fixture("kitti-odometry-00");
    assert_eq!(halflow::io::read_poses(&seq.join("poses.txt")).unwrap().len(), 4);
    halflow::io::read_calib_tr(&seq.join("calib.txt")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let o = halflow(&["simulate", "sim", "--frames", "60", "--columns", "100", "--seed", "5"], dir.path());
    assert_ok(&o, "simulate");
    let sim = dir.path().join("sim");
    assert_eq!(halflow::io::read_poses(&sim.join("poses.txt")).unwrap().len(), 60);
    halflow::io::read_calib_tr(&sim.join("calib.txt")).unwrap();
}

#[test]
fn flow_with_an_oversized_weights_file_or_header_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("big.safetensors");
    let limit = halflow::weights::MAX_WEIGHTS_BYTES;
    std::fs::File::create(&w).unwrap().set_len(limit + 1).unwrap(); // sparse: costs no disk
    let args = ["flow", &kitti(0), &kitti(1), "-o", "out.npy", "--weights", "big.safetensors"];
    let cause = format!("{} bytes is too large for a weights file (limit {limit} bytes)", limit + 1);
    fails_cleanly(dir.path(), &args, "out.npy", "big.safetensors", &[&cause], std::slice::from_ref(&w));
    // A header claiming more than the file holds, and one over the header cap.
    let header_cap = halflow::weights::MAX_HEADER_BYTES as u64;
    for (claimed, file_len, cause) in
        [(1u64 << 40, 4096, "runs past the end"), (header_cap + 1, header_cap + 64, "exceeds the limit")]
    {
        let mut f = std::fs::File::create(&w).unwrap();
        std::io::Write::write_all(&mut f, &claimed.to_le_bytes()).unwrap();
        f.set_len(file_len).unwrap();
        drop(f);
        fails_cleanly(
            dir.path(),
            &args,
            "out.npy",
            "big.safetensors",
            &["not a safetensors file", cause],
            std::slice::from_ref(&w),
        );
    }
}
