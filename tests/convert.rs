//! `halflow convert` and the TF tensor bundle reader.
//!
//! The real released index (`../shared/fixtures/halflow-official.ckpt.index`)
//! records the crc32c of the real data, which is not available here, so a
//! synthetic data file can never pass its CRC check. Hence:
//! - the real index is parsed and checked against the manifest (names,
//!   shapes, value counts, layout), and converting it with a zero-filled data
//!   file must fail on the CRC;
//! - the end-to-end conversion uses a synthetic bundle written by the small
//!   SSTable/BundleEntryProto writer below, with the real index's variable
//!   names and shapes and known values, so every value can be checked.

use std::path::{Path, PathBuf};

use halflow::rng::fnv1a64;
use halflow::weights::tf_bundle::{is_optimizer_state, read_index, BundleEntry};
use halflow::weights::{convert_checkpoint, manifest, Weights};

/// A file of the shared fixtures: `../shared/fixtures` beside the checkout
/// (the main repo), or one level further up (a worktree under `wt/`).
fn fixture(rel: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let candidates = [root.join("../shared/fixtures").join(rel), root.join("../../shared/fixtures").join(rel)];
    candidates.iter().find(|p| p.exists()).cloned().unwrap_or_else(|| panic!("fixture {rel} not found at {candidates:?}"))
}

fn real_index() -> PathBuf {
    fixture("halflow-official.ckpt.index")
}

fn mask(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A value that identifies both the tensor and the element.
fn known_value(tf_name: &str, i: usize) -> f32 {
    (fnv1a64(tf_name) % 1000) as f32 + (i % 997) as f32 / 1024.0
}

/// One variable of a synthetic checkpoint.
struct Var {
    name: String,
    shape: Vec<i64>,
    data: Vec<f32>,
}

/// The real index's variables (all model variables, plus a few optimiser
/// entries that conversion must drop), filled with [`known_value`].
fn real_vars() -> Vec<Var> {
    let index = read_index(&real_index()).unwrap();
    let keep_optimizer = ["beta1_power", "Variable", "fc1/weights/Adam", "fc1/weights/Adam_1"];
    index
        .entries
        .iter()
        .filter(|e| !is_optimizer_state(&e.name) || keep_optimizer.contains(&e.name.as_str()))
        .map(|e| Var {
            name: e.name.clone(),
            shape: e.shape.clone(),
            data: (0..e.num_elements() as usize).map(|i| known_value(&e.name, i)).collect(),
        })
        .collect()
}

/// An uncompressed LevelDB block: prefix-compressed entries, restarts every 16.
fn build_block(entries: &[(Vec<u8>, Vec<u8>)]) -> Vec<u8> {
    let (mut out, mut restarts, mut prev): (Vec<u8>, Vec<u32>, &[u8]) = (vec![], vec![], &[]);
    for (i, (k, v)) in entries.iter().enumerate() {
        let shared = if i % 16 == 0 {
            restarts.push(out.len() as u32);
            0
        } else {
            k.iter().zip(prev).take_while(|(a, b)| a == b).count()
        };
        put_varint(&mut out, shared as u64);
        put_varint(&mut out, (k.len() - shared) as u64);
        put_varint(&mut out, v.len() as u64);
        out.extend_from_slice(&k[shared..]);
        out.extend_from_slice(v);
        prev = k;
    }
    if restarts.is_empty() {
        restarts.push(0);
    }
    for r in &restarts {
        out.extend_from_slice(&r.to_le_bytes());
    }
    out.extend_from_slice(&(restarts.len() as u32).to_le_bytes());
    out
}

/// Appends a block and its trailer; returns its handle (offset, size).
fn push_block(file: &mut Vec<u8>, block: &[u8], compression: u8) -> (u64, u64) {
    let offset = file.len() as u64;
    file.extend_from_slice(block);
    file.push(compression);
    let crc = mask(crc32c::crc32c_append(crc32c::crc32c(block), &[compression]));
    file.extend_from_slice(&crc.to_le_bytes());
    (offset, block.len() as u64)
}

fn entry_proto(shape: &[i64], offset: u64, size: u64, crc: u32) -> Vec<u8> {
    let mut shape_msg = vec![];
    for &d in shape {
        let mut dim = vec![0x08];
        put_varint(&mut dim, d as u64);
        shape_msg.push(0x12);
        put_varint(&mut shape_msg, dim.len() as u64);
        shape_msg.extend(dim);
    }
    let mut v = vec![0x08, 0x01, 0x12]; // dtype DT_FLOAT, shape
    put_varint(&mut v, shape_msg.len() as u64);
    v.extend(shape_msg);
    v.push(0x20);
    put_varint(&mut v, offset);
    v.push(0x28);
    put_varint(&mut v, size);
    v.push(0x35);
    v.extend_from_slice(&crc.to_le_bytes());
    v
}

/// Writes `prefix.index` and `prefix.data-00000-of-00001` as TF would
/// (entries sorted by name, several data blocks); `compression` is the type
/// byte written in every block trailer.
fn write_bundle(prefix: &Path, vars: &[Var], compression: u8) {
    let mut vars: Vec<&Var> = vars.iter().collect();
    vars.sort_by(|a, b| a.name.cmp(&b.name));
    let mut data = vec![];
    let mut entries = vec![(vec![], vec![0x08, 0x01, 0x1a, 0x02, 0x08, 0x01])]; // header: 1 shard, version 1
    for v in vars {
        let bytes: Vec<u8> = v.data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let proto = entry_proto(&v.shape, data.len() as u64, bytes.len() as u64, mask(crc32c::crc32c(&bytes)));
        data.extend(bytes);
        entries.push((v.name.as_bytes().to_vec(), proto));
    }
    let mut file = vec![];
    let mut index_entries = vec![];
    for chunk in entries.chunks(100) {
        let (off, size) = push_block(&mut file, &build_block(chunk), compression);
        let mut handle = vec![];
        put_varint(&mut handle, off);
        put_varint(&mut handle, size);
        index_entries.push((chunk.last().unwrap().0.clone(), handle));
    }
    let meta = push_block(&mut file, &build_block(&[]), compression);
    let index = push_block(&mut file, &build_block(&index_entries), compression);
    let mut footer = vec![];
    for v in [meta.0, meta.1, index.0, index.1] {
        put_varint(&mut footer, v);
    }
    footer.resize(40, 0);
    footer.extend_from_slice(&0xdb47_7524_8b80_fb57u64.to_le_bytes());
    file.extend(footer);
    std::fs::write(with_suffix(prefix, ".index"), file).unwrap();
    std::fs::write(with_suffix(prefix, ".data-00000-of-00001"), data).unwrap();
}

fn with_suffix(prefix: &Path, suffix: &str) -> PathBuf {
    PathBuf::from(format!("{}{suffix}", prefix.display()))
}

/// Writes a synthetic bundle built from `vars` in a fresh temp dir.
fn bundle(vars: &[Var]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("model.ckpt");
    write_bundle(&prefix, vars, 0);
    (dir, prefix)
}

fn convert_err(prefix: &Path) -> String {
    convert_checkpoint(prefix).map(|_| ()).unwrap_err().to_string()
}

#[test]
fn real_index_maps_to_the_manifest() {
    let index = read_index(&real_index()).unwrap();
    assert_eq!(index.num_shards, 1);
    assert_eq!(index.entries.len(), 1125);
    let model: Vec<&BundleEntry> = index.entries.iter().filter(|e| !is_optimizer_state(&e.name)).collect();
    assert_eq!(model.len(), 478);
    let m = manifest();
    let (mut trainable, mut stats) = (0u64, 0u64);
    for e in &model {
        let t = m.get_tf(&e.name).unwrap_or_else(|| panic!("{} not in the manifest", e.name));
        let tf_shape: Vec<i64> = t.tf_shape.iter().map(|&d| d as i64).collect();
        assert_eq!(e.shape, tf_shape, "{}", e.name);
        assert_eq!(e.dtype, 1, "{}", e.name);
        assert_eq!(e.size, e.num_elements() * 4, "{}", e.name);
        assert!(e.crc32c.is_some(), "{}", e.name);
        if e.name.ends_with("moving_mean") || e.name.ends_with("moving_variance") {
            stats += e.num_elements();
        } else {
            trainable += e.num_elements();
        }
    }
    assert_eq!(trainable, 4_740_559);
    assert_eq!(stats, 29_824);
    // The entries tile the data file without gaps or overlaps.
    let mut spans: Vec<(u64, u64)> = index.entries.iter().map(|e| (e.offset, e.size)).collect();
    spans.sort_unstable();
    let mut end = 0;
    for (offset, size) in spans {
        assert_eq!(offset, end);
        end = offset + size;
    }
}

#[test]
fn real_index_with_foreign_data_fails_the_crc_check() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("bestmodel.ckpt");
    std::fs::copy(real_index(), with_suffix(&prefix, ".index")).unwrap();
    let index = read_index(&real_index()).unwrap();
    let len = index.entries.iter().map(|e| e.offset + e.size).max().unwrap();
    let data = std::fs::File::create(with_suffix(&prefix, ".data-00000-of-00001")).unwrap();
    data.set_len(len).unwrap(); // all zeros, right size
    let e = convert_err(&prefix);
    // The first manifest tensor is the first to be read.
    assert!(e.contains("bestmodel.ckpt.data-00000-of-00001: tensor fa_layer4/conv_0/biases: crc32c mismatch"), "{e}");
}

#[test]
fn synthetic_bundle_converts_every_value_to_its_tensor() {
    let vars = real_vars();
    let (dir, prefix) = bundle(&vars);
    let out = dir.path().join("out.safetensors");
    let w = convert_checkpoint(&prefix).unwrap();
    w.save(&out, &w.metadata).unwrap();
    let w = Weights::load(&out).unwrap();
    assert_eq!(w.metadata["source"], "model.ckpt (converted)");
    assert_eq!(w.len(), 478);
    for t in &manifest().tensors {
        let got = w.get(&t.name);
        assert_eq!(got.shape, t.shape, "{}", t.name);
        let want: Vec<f32> = (0..got.data.len()).map(|i| known_value(&t.tf_name, i)).collect();
        assert!(got.data == want, "{} holds other values", t.name);
    }
    // The .index path and a data shard path name the same checkpoint.
    let via_index = convert_checkpoint(&with_suffix(&prefix, ".index")).unwrap();
    assert_eq!(via_index.get("fc1.weight"), w.get("fc1.weight"));
    let via_data = convert_checkpoint(&with_suffix(&prefix, ".data-00000-of-00001")).unwrap();
    assert_eq!(via_data.get("flow1.bias"), w.get("flow1.bias"));
}

#[test]
fn cli_convert_writes_loadable_weights() {
    let (dir, prefix) = bundle(&real_vars());
    let out = dir.path().join("w.safetensors");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_halflow"))
        .args(["convert".as_ref(), prefix.as_os_str(), "-o".as_ref(), out.as_os_str()])
        .args(["--meta", "preset=kitti"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let w = Weights::load(&out).unwrap();
    assert_eq!(w.metadata["preset"], "kitti");
    assert_eq!(w.get("sa1.layer0.conv0.weight").data[5], known_value("sa1/layer0/conv0/weights", 5));

    let missing = dir.path().join("nothing.ckpt");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_halflow"))
        .args(["convert".as_ref(), missing.as_os_str(), "-o".as_ref(), out.as_os_str()])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("nothing.ckpt: not a checkpoint"), "{stderr}");
}

#[test]
fn truncated_data_file_is_an_error_naming_file_and_tensor() {
    let (_dir, prefix) = bundle(&real_vars());
    let data = with_suffix(&prefix, ".data-00000-of-00001");
    let len = std::fs::metadata(&data).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&data).unwrap().set_len(len / 2).unwrap();
    let e = convert_err(&prefix);
    assert!(e.contains("model.ckpt.data-00000-of-00001: tensor "), "{e}");
    assert!(e.contains("(truncated?)"), "{e}");
}

#[test]
fn missing_variable_is_an_error() {
    let vars: Vec<Var> = real_vars().into_iter().filter(|v| v.name != "fc1/biases").collect();
    let (_dir, prefix) = bundle(&vars);
    let e = convert_err(&prefix);
    assert!(e.ends_with("model.ckpt.index: missing variable fc1/biases (for fc1.bias)"), "{e}");
}

#[test]
fn wrong_shape_is_an_error() {
    let mut vars = real_vars();
    let v = vars.iter_mut().find(|v| v.name == "fc1/weights").unwrap();
    v.shape = vec![1, 128, 256];
    let (_dir, prefix) = bundle(&vars);
    let e = convert_err(&prefix);
    assert!(e.ends_with("variable fc1/weights has shape [1, 128, 256], expected [1, 256, 128]"), "{e}");
}

#[test]
fn bad_crc_is_an_error() {
    let (_dir, prefix) = bundle(&real_vars());
    let data = with_suffix(&prefix, ".data-00000-of-00001");
    let index = read_index(&with_suffix(&prefix, ".index")).unwrap();
    let target = index.entries.iter().find(|e| e.name == "sa1/layer0/conv0/weights").unwrap();
    let mut bytes = std::fs::read(&data).unwrap();
    bytes[target.offset as usize + 3] ^= 0x40;
    std::fs::write(&data, bytes).unwrap();
    let e = convert_err(&prefix);
    assert!(e.contains("tensor sa1/layer0/conv0/weights: crc32c mismatch"), "{e}");
}

#[test]
fn unknown_variable_and_compressed_index_are_errors() {
    let mut vars = real_vars();
    vars.push(Var { name: "extra/weights".into(), shape: vec![2], data: vec![0.0; 2] });
    let (_dir, prefix) = bundle(&vars);
    let e = convert_err(&prefix);
    assert!(e.ends_with("unknown variable extra/weights (not optimiser state, not in the manifest)"), "{e}");

    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("snappy.ckpt");
    write_bundle(&prefix, &real_vars(), 1);
    let e = convert_err(&prefix);
    assert!(e.contains("snappy.ckpt.index: block at offset"), "{e}");
    assert!(e.contains("compression type 1; only uncompressed"), "{e}");
}

#[test]
fn corrupt_index_block_is_an_error() {
    let (_dir, prefix) = bundle(&real_vars());
    let index = with_suffix(&prefix, ".index");
    let mut bytes = std::fs::read(&index).unwrap();
    bytes[20] ^= 1; // inside the first data block
    std::fs::write(&index, bytes).unwrap();
    let e = convert_err(&prefix);
    assert!(e.ends_with("model.ckpt.index: block at offset 0 has a bad checksum (file corrupt?)"), "{e}");
    std::fs::write(&index, b"not a table at all, but long enough to hold a footer.....").unwrap();
    assert!(convert_err(&prefix).ends_with("not a TF checkpoint index (bad table magic)"));
}

#[test]
fn tf_named_safetensors_converts_with_squeezed_shapes() {
    let tf_named = fixture("official-graph-ft3d/weights-tfnames.safetensors");
    let w = convert_checkpoint(&tf_named).unwrap();
    assert_eq!(w.len(), 478);
    assert_eq!(w.metadata["source"], "weights-tfnames.safetensors (converted)");
    let bytes = std::fs::read(&tf_named).unwrap();
    let src = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    for (tf, ours, shape) in [
        ("sa1/layer0/conv0/weights", "sa1.layer0.conv0.weight", vec![6, 16]),
        ("fc1/weights", "fc1.weight", vec![256, 128]),
        ("fc1/bn/moving_variance", "fc1.bn.moving_variance", vec![128]),
        ("flow3/biases", "flow3.bias", vec![3]),
    ] {
        let view = src.tensor(tf).unwrap();
        let want: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        let got = w.get(ours);
        assert_eq!(got.shape, shape, "{ours}");
        assert_eq!(got.data, want, "{ours}");
    }
}
