//! Replays every input under `tests/regressions/<target>/` (crashes the fuzz
//! targets of `fuzz/` once found, since fixed) through the same entry point
//! as that target, on stable: each must give Ok or an error, never a panic.
//! A folder whose name is no known target fails the test.

use std::path::{Path, PathBuf};

use halflow::io::poses::{parse_calib_matrix, parse_calib_tr, parse_poses};
use halflow::recording::{decode_pointcloud2, Encoding};
use halflow::weights::tf_bundle::{parse_index, parse_tensor};
use halflow::weights::{convert_bundle_bytes, convert_tf_safetensors_bytes, parse_safetensors};

fn regressions_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/regressions")
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// What the fuzz target of the same name does with `data` (point clouds:
/// `io::parse_cloud`, the entry point of their targets).
fn replay(target: &str, data: &[u8]) {
    match target {
        "read_safetensors" => {
            let _ = parse_safetensors(data, "regression.safetensors");
            let _ = convert_tf_safetensors_bytes(data, "regression-tf.safetensors");
        }
        "read_tf_index" => {
            if let Ok(index) = parse_index(data, "regression.index") {
                for entry in &index.entries {
                    let _ = (entry.num_elements(), entry.f32_bytes());
                }
            }
        }
        "read_tf_bundle" => {
            let Some((len, rest)) = data.split_first_chunk::<4>() else {
                return;
            };
            let (index, shard) = rest.split_at((u32::from_le_bytes(*len) as usize).min(rest.len()));
            if let Ok(parsed) = parse_index(index, "regression.index") {
                for entry in parsed.entries.iter().take(256) {
                    let _ = parse_tensor("regression.data-00000-of-00001", shard, entry);
                }
            }
            let _ = convert_bundle_bytes(index, shard, "regression");
        }
        "read_poses" => {
            if let Some(t) = text(data) {
                let _ = parse_poses(t, "regression-poses.txt");
            }
        }
        "read_calib" => {
            if let Some(t) = text(data) {
                let _ = parse_calib_tr(t, "regression-calib.txt");
                for key in ["P0", "P_rect_02", "R0_rect"] {
                    let _ = parse_calib_matrix(t, "regression-calib.txt", key);
                }
            }
        }
        "read_bin" | "read_npy" | "read_npz" | "read_ply" | "read_pcd" | "read_las" => {
            let ext = target.trim_start_matches("read_");
            let name = Path::new("regression").with_extension(ext);
            if let Err(e) = halflow::io::parse_cloud(data, ext, &name) {
                assert!(!e.to_string().contains('\n'), "{target}: multi-line error {e}");
            }
        }
        "read_pointcloud2" => {
            for encoding in [Encoding::Ros1, Encoding::Cdr] {
                if let Err(e) = decode_pointcloud2(data, encoding, Path::new("regression.msg")) {
                    assert!(!e.to_string().contains('\n'), "{target}: multi-line error {e}");
                }
            }
        }
        other => panic!("tests/regressions/{other}: no fuzz target of that name"),
    }
}

#[test]
fn every_saved_crash_input_is_handled_without_panic() {
    let Ok(dirs) = std::fs::read_dir(regressions_dir()) else {
        return; // nothing saved yet
    };
    let mut replayed = 0;
    for dir in dirs {
        let dir = dir.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let target = dir.file_name().unwrap().to_string_lossy().into_owned();
        for file in std::fs::read_dir(&dir).unwrap() {
            let file = file.unwrap().path();
            let data = std::fs::read(&file).unwrap();
            let outcome = std::panic::catch_unwind(|| replay(&target, &data));
            assert!(outcome.is_ok(), "{} panicked", file.display());
            replayed += 1;
        }
    }
    eprintln!("replayed {replayed} regression inputs");
}

#[test]
fn fuzz_seeds_parse_as_far_as_expected() {
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let read = |rel: &str| std::fs::read(seeds.join(rel)).unwrap();
    assert_eq!(parse_poses(text(&read("read_poses/kitti-00-poses.txt")).unwrap(), "p").unwrap().len(), 4);
    assert!(parse_calib_tr(text(&read("read_calib/kitti-00-calib.txt")).unwrap(), "c").is_ok());
    assert!(parse_calib_tr(text(&read("read_calib/velo-to-cam.txt")).unwrap(), "c").is_ok());
    assert_eq!(parse_index(&read("read_tf_index/halflow-official.ckpt.index"), "i").unwrap().entries.len(), 1125);
    let bundle = read("read_tf_bundle/small-bundle");
    let (index, shard) = bundle[4..].split_at(u32::from_le_bytes(bundle[..4].try_into().unwrap()) as usize);
    let parsed = parse_index(index, "i").unwrap();
    assert_eq!(parsed.entries.len(), 3);
    for e in &parsed.entries {
        parse_tensor("d", shard, e).unwrap();
    }
    // The crafted weights parse and get as far as the manifest check.
    let e = parse_safetensors(&read("read_safetensors/two-tensors.safetensors"), "w").unwrap_err().to_string();
    assert!(e.contains("missing tensor"), "{e}");
    let e = parse_safetensors(&read("read_safetensors/sim-header.safetensors"), "w").unwrap_err().to_string();
    assert!(e.contains("has shape [0"), "{e}");
    let e = convert_tf_safetensors_bytes(&read("read_safetensors/tf-names.safetensors"), "w").unwrap_err().to_string();
    assert!(e.contains("missing variable"), "{e}");
}

#[test]
fn hand_made_regressions_reach_the_check_that_fixed_them() {
    let dir = regressions_dir();
    // A key of 2^64 - 1 bytes: the old reader's length sum wrapped and sliced backwards.
    let index = std::fs::read(dir.join("read_tf_index/key-length-wraps.index")).unwrap();
    let e = parse_index(&index, "k.index").unwrap_err().to_string();
    assert_eq!(e, format!("k.index: key length {} exceeds 4096", u64::MAX));
    // A shape of 2^40 x 2^40 floats: the old element count wrapped.
    let bundle = std::fs::read(dir.join("read_tf_bundle/shape-product-wraps")).unwrap();
    let (index, shard) = bundle[4..].split_at(u32::from_le_bytes(bundle[..4].try_into().unwrap()) as usize);
    let entry = &parse_index(index, "s.index").unwrap().entries[0];
    let e = parse_tensor("s.data", shard, entry).unwrap_err().to_string();
    assert_eq!(e, "s.data: tensor fc1/weights: shape [1099511627776, 1099511627776] is too large");
}
