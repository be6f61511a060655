//! Replays every input under `tests/regressions/<target>/` (crashes the fuzz
//! targets of `fuzz/` once found, since fixed) through the same entry point
//! as that target, on stable: each must give Ok or an error, never a panic.
//! A folder whose name is no known target fails the test.

use std::path::{Path, PathBuf};

mod cli_support;
use cli_support::{find, patched};

use halflow::io::poses::{parse_calib_matrix, parse_calib_tr, parse_poses};
use halflow::recording::{decode_pointcloud2, Encoding, Recording};
use halflow::weights::tf_bundle::{parse_index, parse_tensor};
use halflow::weights::{convert_bundle_bytes, convert_tf_safetensors_bytes, parse_safetensors};

fn regressions_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/regressions")
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// `result`'s error, if any, is one line.
fn check<T>(target: &str, result: halflow::Result<T>) -> Option<T> {
    result.map_err(|e| assert!(!e.to_string().contains('\n'), "{target}: multi-line error {e}")).ok()
}

/// What `fuzz/fuzz_targets/read_recording.rs` does: the bytes as `.mcap` and
/// as `.bag`, topics listed, each topic's clouds decoded (16 topics at most),
/// the first topic streamed to the end, a missing topic asked for.
fn replay_recording(target: &str, data: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    for name in ["regression.mcap", "regression.bag", "regression.db3"] {
        let path = dir.path().join(name);
        std::fs::write(&path, data).unwrap();
        let Some(rec) = check(target, Recording::open(&path)) else { continue };
        let Some(topics) = check(target, rec.topics()) else { continue };
        for topic in topics.iter().take(16) {
            check(target, rec.clouds(&topic.name));
        }
        if let Some(first) = topics.first() {
            for cloud in rec.stream(&first.name, 1) {
                check(target, cloud);
            }
        }
        check(target, rec.clouds("/not-a-topic-of-this-recording"));
    }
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
            // read_npz drives the evaluation reader too.
            if let (true, Ok(mut npz)) = (ext == "npz", halflow::io::Npz::from_bytes(data.to_vec(), &name)) {
                for names in [&["pos1", "points1"][..], &["pos2", "points2"], &["gt", "flow"]] {
                    let _ = npz.points(names);
                }
                let _ = npz.flags("valid_mask1");
            }
        }
        "read_pointcloud2" => {
            for encoding in [Encoding::Ros1, Encoding::Cdr] {
                if let Err(e) = decode_pointcloud2(data, encoding, Path::new("regression.msg")) {
                    assert!(!e.to_string().contains('\n'), "{target}: multi-line error {e}");
                }
            }
        }
        "read_recording" => replay_recording(target, data),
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
    // Each recording seed holds 2 clouds on /points and 2 strings on /status.
    let bags = ["plain.bag", "lz4.bag", "bz2.bag"];
    let ros2 = ["plain.mcap", "zstd-chunks.mcap", "zstd-messages.mcap", "plain.db3", "zstd-messages.db3"];
    for seed in bags.into_iter().chain(ros2) {
        let rec = Recording::open(&seeds.join("read_recording").join(seed)).unwrap();
        let topics: Vec<(String, u64)> = rec.topics().unwrap().into_iter().map(|t| (t.name, t.count)).collect();
        assert_eq!(topics, [("/points".to_owned(), 2), ("/status".to_owned(), 2)], "{seed}");
        assert_eq!(rec.clouds("/points").unwrap().len(), 2, "{seed}");
    }
}

#[test]
fn recording_chunks_claiming_more_than_the_decoded_cap_are_refused() {
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/read_recording");
    let dir = tempfile::tempdir().unwrap();
    let claim = 3u64 << 30; // 3 GiB, above io::limits::MAX_DECODED_BYTES
    let open_err = |name: &str, bytes: Vec<u8>| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        Recording::open(&path).and_then(|r| r.topics()).unwrap_err().to_string()
    };
    // MCAP: the first record after the header is the zstd chunk; its uncompressed
    // size sits 16 bytes into its body (after the start and end times).
    let mcap = std::fs::read(seeds.join("zstd-chunks.mcap")).unwrap();
    let header_len = u64::from_le_bytes(mcap[9..17].try_into().unwrap()) as usize;
    let chunk = 8 + 9 + header_len;
    assert_eq!(mcap[chunk], 0x06, "the seed's second record should be a chunk");
    let e = open_err("big.mcap", patched(&mcap, chunk + 9 + 16, &claim.to_le_bytes()));
    assert!(e.contains("big.mcap") && e.contains("declares 3221225472 bytes (more than 2147483648)"), "{e}");
    // ROS 1: bz2 has no ratio bound, so only the cap stops the crate's reservation.
    let bag = std::fs::read(seeds.join("bz2.bag")).unwrap();
    let size = find(&bag, b"size=") + 5;
    let e = open_err("big.bag", patched(&bag, size, &(claim as u32).to_le_bytes()));
    assert!(e.contains("big.bag") && e.contains("declares 3221225472 bytes") && e.contains("(at most 2147483648)"), "{e}");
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
