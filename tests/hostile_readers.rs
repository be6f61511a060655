//! Hostile point-cloud files (the hostile-input audit): every cause gives one error naming
//! the file and the cause, never a panic. Each input is small or sparse, and
//! each refusal happens before the claimed size is read or allocated, so the
//! time is bounded by construction (no timed assertions).

use std::io::Write;
use std::path::{Path, PathBuf};

use halflow::io;

fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// The error of reading `path`: one line, naming the file (or `file.npz/member`), containing `cause`.
fn refused(path: &Path, cause: &str) -> String {
    let e = io::read_cloud(path).expect_err("hostile file was accepted").to_string();
    assert!(e.starts_with(&format!("{}: ", path.display())) || e.starts_with(&format!("{}/", path.display())), "{e}");
    assert!(!e.contains('\n'), "{e}");
    assert!(e.contains(cause), "expected {cause:?} in: {e}");
    e
}

fn npy_bytes(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    b.extend_from_slice(dict.as_bytes());
    b.extend_from_slice(data);
    b
}

#[test]
fn npy_nested_brackets_header() {
    // The 312-byte header that never finishes in the dependency's parser.
    let d = tempfile::tempdir().unwrap();
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {}3{}}}", "(".repeat(125), ")".repeat(125));
    refused(&write(&d, "deep.npy", &npy_bytes(&dict, &[])), "nests brackets");
    let list = format!("{{'descr': {}'<f4'{}, 'fortran_order': False, 'shape': (1, 3)}}", "[".repeat(140), "]".repeat(140));
    refused(&write(&d, "deep2.npy", &npy_bytes(&list, &[])), "nests brackets");
}

#[test]
fn npy_huge_shapes() {
    let d = tempfile::tempdir().unwrap();
    let cols = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 4611686018427387904), }", &[0; 64]);
    refused(&write(&d, "cols.npy", &cols), "overflows");
    let cols = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 5000), }", &[0; 20000]);
    refused(&write(&d, "cols2.npy", &cols), "5000 columns");
    let wrap = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904, 4), }", &[0; 64]);
    refused(&write(&d, "wrap.npy", &wrap), "overflows");
    let rows = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (60000000, 3), }", &[0; 64]);
    refused(&write(&d, "rows.npy", &rows), "truncated");
    let long =
        npy_bytes(&format!("{{'descr': '<f4', 'fortran_order': False, 'shape': (1, 3), {}}}", " ".repeat(60000)), &[0; 12]);
    assert!(io::read_cloud(&write(&d, "long.npy", &long)).is_ok(), "a long but plain header is fine");
}

fn npz(members: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut zip = zip::ZipWriter::new(&mut out);
    for (name, bytes) in members {
        zip.start_file(*name, zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Deflated)).unwrap();
        zip.write_all(bytes).unwrap();
    }
    zip.finish().unwrap();
    drop(zip);
    out.into_inner()
}

#[test]
fn npz_inflation_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    // A header claiming 2.4 GB of float64 (a tiny member): refused before inflating the data.
    let bomb = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (50000000, 6), }", &[0; 4096]);
    let p = write(&d, "bomb.npz", &npz(&[("points.npy", bomb)]));
    refused(&p, "more than the 2147483648 allowed");
    // 24 MB claimed from a few hundred compressed bytes: more than deflate can hold.
    let claim = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 3), }", &[7; 100]);
    refused(&write(&d, "claim.npz", &npz(&[("pos1.npy", claim)])), "compressed bytes can hold");
    // And a well-formed member still reads.
    let ok = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", &[0; 24]);
    assert_eq!(io::read_cloud(&write(&d, "ok.npz", &npz(&[("pos1.npy", ok)]))).unwrap().len(), 2);
    refused(&write(&d, "junk.npz", b"PK\x03\x04 not really a zip"), "not an .npz file");
}

#[test]
fn sparse_huge_files_are_not_read_whole() {
    let d = tempfile::tempdir().unwrap();
    let sparse = |name: &str, head: &[u8]| {
        let p = write(&d, name, head);
        std::fs::OpenOptions::new().write(true).open(&p).unwrap().set_len(2_500_000_000).unwrap();
        p
    };
    // Without magic bytes: refused after reading the first 4 KiB.
    refused(&sparse("zeros.ply", b""), "no 'ply' magic");
    refused(&sparse("zeros.npy", b""), "magic");
    refused(&sparse("zeros.las", b""), "LASF");
    // With them: refused by size before the rest is read.
    refused(&sparse("big.ply", b"ply\nformat ascii 1.0\n"), "more than the 2147483648 bytes");
    refused(&sparse("big.bin", b""), "more than the supported maximum");
}

#[test]
fn ply_misaligned_records() {
    let d = tempfile::tempdir().unwrap();
    let head = "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let mut b = head.as_bytes().to_vec();
    b.extend([0u8; 28]); // 2 records of 12 bytes + 4 stray bytes
    refused(&write(&d, "mis.ply", &b), "misaligned");
    b.truncate(b.len() - 4);
    assert_eq!(io::read_cloud(&write(&d, "ok.ply", &b)).unwrap().len(), 2);
}

#[test]
fn ply_end_header_in_a_comment() {
    let d = tempfile::tempdir().unwrap();
    let text = "ply\nformat ascii 1.0\ncomment end_header\nelement vertex 2\nproperty float x\nproperty float y\n\
                property float z\nend_header\n1 2 3\n4 5 6\n";
    let c = io::read_cloud(&write(&d, "c.ply", text.as_bytes())).unwrap();
    assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    refused(&write(&d, "none.ply", b"ply\nformat ascii 1.0\ncomment end_header\n"), "no end_header");
}

#[test]
fn ply_skip_loops_end_with_the_file() {
    let d = tempfile::tempdir().unwrap();
    let vertex = "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    // 2^63 list items before the vertices, a few bytes of body: ends at the file's end.
    let lists =
        format!("ply\nformat binary_little_endian 1.0\nelement junk 9223372036854775807\nproperty list uchar int a\n{vertex}");
    let mut b = lists.into_bytes();
    b.extend([0u8; 40]);
    refused(&write(&d, "lists.ply", &b), "truncated");
    let scalars = format!("ply\nformat binary_big_endian 1.0\nelement junk 9223372036854775807\nproperty double a\n{vertex}");
    refused(&write(&d, "scalars.ply", scalars.as_bytes()), "overflows");
    // Elements without properties take no bytes: nothing to loop over.
    let empty = format!("ply\nformat ascii 1.0\nelement junk 18446744073709551615\n{vertex}1 2 3\n");
    assert_eq!(io::read_cloud(&write(&d, "empty.ply", empty.as_bytes())).unwrap().len(), 1);
    let ascii =
        format!("ply\nformat ascii 1.0\nelement junk 9223372036854775807\nproperty list uchar int a\n{vertex}1e300 1 2 3\n");
    refused(&write(&d, "ascii.ply", ascii.as_bytes()), "end of ascii data");
    let long = format!("ply\nformat ascii 1.0\n{}{vertex}1 2 3\n", "comment x\n".repeat(110_000));
    refused(&write(&d, "long.ply", long.as_bytes()), "header is longer than");
}

const PCD: &str = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";

#[test]
fn pcd_sizes_are_checked() {
    let d = tempfile::tempdir().unwrap();
    let count = PCD.replace("COUNT 1 1 1", "COUNT 1 1 4611686018427387904") + "DATA binary\n";
    refused(&write(&d, "count.pcd", count.as_bytes()), "COUNT");
    let wh = PCD.replace("WIDTH 2\nHEIGHT 1\nPOINTS 2\n", "WIDTH 4294967296\nHEIGHT 4294967296\n") + "DATA binary\n";
    refused(&write(&d, "wh.pcd", wh.as_bytes()), "overflows");
    let claim = PCD.replace("POINTS 2", "POINTS 40000000") + "DATA ascii\n1 2 3\n";
    refused(&write(&d, "claim.pcd", claim.as_bytes()), "ascii data has 1 points");
    let mut c = (PCD.to_string() + "DATA binary_compressed\n").into_bytes();
    c.extend(10u32.to_le_bytes());
    c.extend(4_000_000_000u32.to_le_bytes());
    c.extend([0u8; 10]);
    refused(&write(&d, "inflate.pcd", &c), "the header needs 24");
    let mut c = (PCD.to_string() + "DATA binary_compressed\n").into_bytes();
    c.extend(4u32.to_le_bytes());
    c.extend(24u32.to_le_bytes());
    c.extend([0xE0, 0xFF, 0x10, 0]); // a back-reference before the start
    refused(&write(&d, "lzf.pcd", &c), "corrupt");
    refused(&write(&d, "types.pcd", (PCD.replace("TYPE F F F", "TYPE F F Q") + "DATA ascii\n").as_bytes()), "unsupported TYPE");
}

#[test]
fn coordinates_too_large_for_float32_distances() {
    let d = tempfile::tempdir().unwrap();
    let mut b = Vec::new();
    for v in [1.0f32, 2.0, 3.0, 0.5, 1e37, 0.0, 0.0, 0.5] {
        b.extend(v.to_le_bytes());
    }
    let e = refused(&write(&d, "far.bin", &b), "1e14 m limit");
    assert!(e.contains("point 1"), "{e}");
    // NaN and inf are not "too large": dropped later, with a count.
    let mut b = Vec::new();
    for v in [1.0f32, 2.0, 3.0, 0.5, f32::INFINITY, f32::NAN, 0.0, 0.5] {
        b.extend(v.to_le_bytes());
    }
    let mut c = io::read_cloud(&write(&d, "nan.bin", &b)).unwrap();
    assert_eq!(io::drop_non_finite(&mut c), 1);
    let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n2e15 0 0\n";
    refused(&write(&d, "far.ply", text.as_bytes()), "limit");
}

#[test]
fn las_header_sizes_are_checked() {
    let d = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rel = "shared/fixtures/peer-formats/pdal-simple.las";
    let src = [root.join("..").join(rel), root.join("../..").join(rel)].into_iter().find(|p| p.exists()).unwrap();
    let good = std::fs::read(src).unwrap();
    // Legacy point count at byte 107: claim more points than the file holds, then more than the cap.
    let mut b = good.clone();
    b[107..111].copy_from_slice(&2_000_000u32.to_le_bytes());
    refused(&write(&d, "count.las", &b), "truncated");
    b[107..111].copy_from_slice(&u32::MAX.to_le_bytes());
    refused(&write(&d, "cap.las", &b), "more than the supported maximum");
    refused(&write(&d, "short.las", &good[..200]), "bad LAS header");
    let mut b = good.clone();
    b[96..100].copy_from_slice(&u32::MAX.to_le_bytes()); // offset to point data
    refused(&write(&d, "offset.las", &b), "offset to point data");
}

#[test]
fn unknown_output_extension_is_an_error() {
    let e = io::output_format(Path::new("out.xyz")).unwrap_err().to_string();
    assert_eq!(e, "out.xyz: unknown output extension \"xyz\" (supported: .npy, .bin, .ply)");
    assert!(io::output_format(Path::new("out.las")).is_err(), "LAS is read-only");
    assert_eq!(io::output_format(Path::new("a.NPY")).unwrap().ext, "npy");
    assert_eq!(io::default_frame(Path::new("a.laz")), io::Frame::Velodyne);
}

/// `err` is one line that starts with `path` (or `path/member`) and contains `cause`.
fn names_cause(err: &str, path: &Path, cause: &str) {
    assert!(err.starts_with(&format!("{}: ", path.display())) || err.starts_with(&format!("{}/", path.display())), "{err}");
    assert!(!err.contains('\n'), "{err}");
    assert!(err.contains(cause), "expected {cause:?} in: {err}");
}

/// A FIFO at `dir/name`, or `None` where `mkfifo` is missing (the case is skipped).
fn mkfifo(dir: &Path, name: &str) -> Option<PathBuf> {
    let p = dir.join(name);
    match std::process::Command::new("mkfifo").arg(&p).status() {
        Ok(s) if s.success() => Some(p),
        _ => {
            eprintln!("mkfifo is not available: FIFO cases skipped");
            None
        }
    }
}

/// Writes `bytes` into the FIFO `path` from a thread (its open waits for the reader's).
fn feed(path: &Path, bytes: Vec<u8>) -> std::thread::JoinHandle<()> {
    let path = path.to_path_buf();
    std::thread::spawn(move || {
        let _ = std::fs::OpenOptions::new().write(true).open(&path).and_then(|mut f| f.write_all(&bytes));
    })
}

/// Every reader that takes a path, by the extension its file gets: each
/// returns its error message (or "ok").
type Reader = (&'static str, fn(&Path) -> String);

fn message<T>(r: halflow::Result<T>) -> String {
    r.map_or_else(|e| e.to_string(), |_| "ok".into())
}

const READERS: &[Reader] = &[
    ("bin", |p| message(io::read_cloud(p))),
    ("npy", |p| message(io::read_cloud(p))),
    ("npz", |p| message(io::read_cloud(p))),
    ("ply", |p| message(io::read_cloud(p))),
    ("pcd", |p| message(io::read_cloud(p))),
    ("las", |p| message(io::read_cloud(p))),
    ("laz", |p| message(io::read_cloud_f64(p))),
    ("pair.bin", |p| message(io::read_pair_local(p, p))),
    ("flow.bin", |p| message(io::read_raw_xyz(p))),
    ("eval.npz", |p| message(io::Npz::open(p))),
    ("poses.txt", |p| message(io::read_poses(p))),
    ("calib.txt", |p| message(io::read_calib_tr(p))),
    ("calib2.txt", |p| message(io::read_calib_matrix(p, "P0"))),
    ("w.safetensors", |p| message(halflow::weights::Weights::load(p))),
    ("tf.safetensors", |p| message(halflow::weights::convert_checkpoint(p))),
    ("ckpt.index", |p| message(halflow::weights::tf_bundle::read_index(p))),
    ("bag", |p| message(halflow::recording::Recording::open(p))),
    ("mcap", |p| message(halflow::recording::Recording::open(p))),
    ("db3", |p| message(halflow::recording::Recording::open(p))),
    ("mcap.zstd", |p| message(halflow::recording::Recording::open(p))),
    ("db3.zstd", |p| message(halflow::recording::Recording::open(p))),
];

#[test]
fn devices_folders_and_link_loops_are_refused_unread() {
    let d = tempfile::tempdir().unwrap();
    let zero = Path::new("/dev/zero");
    for (ext, read) in READERS {
        let recording = ["bag", "mcap", "db3", "mcap.zstd", "db3.zstd"].contains(ext);
        // A device behind the name: refused before a byte is read (it used to be read to the cap).
        if zero.exists() {
            let p = d.path().join(format!("zero.{ext}"));
            std::os::unix::fs::symlink(zero, &p).unwrap();
            names_cause(&read(&p), &p, "is a character device, not ");
        }
        let p = d.path().join(format!("folder.{ext}"));
        std::fs::create_dir(&p).unwrap();
        // (A folder is a ROS 2 bag to the recording reader.)
        names_cause(&read(&p), &p, if recording { "no .db3 or .mcap storage file" } else { "is a folder, not " });
        // Two links naming each other: the OS's error, named.
        let (p, q) = (d.path().join(format!("loop.{ext}")), d.path().join(format!("loop2.{ext}")));
        std::os::unix::fs::symlink(&q, &p).unwrap();
        std::os::unix::fs::symlink(&p, &q).unwrap();
        names_cause(&read(&p), &p, "symbolic links");
    }
    // A ROS 2 bag folder whose storage file is a folder.
    let bag = d.path().join("bag2");
    std::fs::create_dir_all(bag.join("bag2_0.mcap")).unwrap();
    std::fs::write(bag.join("metadata.yaml"), "rosbag2_bagfile_information: {}\n").unwrap();
    let e = message(halflow::recording::Recording::open(&bag));
    names_cause(&e, &bag.join("bag2_0.mcap"), "is a folder, not a regular file (recordings are");
    // The device itself, under its own name.
    if zero.exists() {
        names_cause(&message(io::read_poses(zero)), zero, "is a character device");
        names_cause(&message(io::read_calib_text(zero)), zero, "is a character device");
        names_cause(&message(halflow::weights::Weights::load(zero)), zero, "is a character device");
    }
}

#[test]
fn pipes_are_read_as_they_come_or_refused() {
    let d = tempfile::tempdir().unwrap();
    // Readers of whole files read a pipe as it comes (bounded by their caps).
    let mut scan = Vec::new();
    for v in [1.0f32, 2.0, 3.0, 0.5, 4.0, 5.0, 6.0, 0.5] {
        scan.extend(v.to_le_bytes());
    }
    let Some(p) = mkfifo(d.path(), "scan.bin") else { return };
    let writer = feed(&p, scan);
    assert_eq!(io::read_cloud(&p).unwrap().points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    writer.join().unwrap();
    let ok = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", &[0; 24]);
    let p = mkfifo(d.path(), "scan.npz").unwrap();
    let writer = feed(&p, npz(&[("pos1.npy", ok)]));
    assert_eq!(io::read_cloud(&p).unwrap().len(), 2);
    writer.join().unwrap();
    // A pipe's size is known at its end: a .bin of 20 bytes is refused then.
    let p = mkfifo(d.path(), "odd.bin").unwrap();
    let writer = feed(&p, vec![0; 20]);
    refused(&p, "not a multiple of 16");
    writer.join().unwrap();
    let p = mkfifo(d.path(), "poses.txt").unwrap();
    let writer = feed(&p, b"1 0 0 0 0 1 0 0 0 0 1 0\n".to_vec());
    assert_eq!(io::read_poses(&p).unwrap().len(), 1);
    writer.join().unwrap();
    // Memory-mapped or SQLite-read recordings and offset-read checkpoint shards
    // need a regular file: a pipe is refused before it is opened (no writer needed).
    for ext in ["bag", "mcap", "db3", "mcap.zstd"] {
        let p = mkfifo(d.path(), &format!("rec.{ext}")).unwrap();
        let e = message(halflow::recording::Recording::open(&p));
        names_cause(&e, &p, "is a pipe (FIFO), not a regular file (recordings are memory-mapped or read by SQLite)");
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rel = "shared/fixtures/halflow-official.ckpt.index";
    let index = [root.join("..").join(rel), root.join("../..").join(rel)].into_iter().find(|p| p.exists()).unwrap();
    std::fs::copy(index, d.path().join("model.ckpt.index")).unwrap();
    let shard = mkfifo(d.path(), "model.ckpt.data-00000-of-00001").unwrap();
    let e = message(halflow::weights::convert_checkpoint(&d.path().join("model.ckpt")));
    names_cause(&e, &shard, "is a pipe (FIFO), not a regular file (tensors are read at their offsets)");
}

/// `n` bytes deflate cannot shrink.
fn noise(n: usize) -> Vec<u8> {
    let mut rng = halflow::rng::SplitMix64::new(7);
    (0..n).map(|_| rng.next_u64() as u8).collect()
}

#[test]
fn npz_bomb_behind_a_small_shape_inflates_only_the_shape() {
    let d = tempfile::tempdir().unwrap();
    // (2, 3) float32 declared; the deflate stream goes on for 1 GiB of zeros (a 1 MiB member),
    // compressed once and copied as three members (pos1, pos2, gt).
    let mut member = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", &[]);
    member.resize(member.len() + (1 << 30), 0);
    let one = npz(&[("pos1.npy", member)]);
    let mut src = zip::ZipArchive::new(std::io::Cursor::new(one)).unwrap();
    let mut out = std::io::Cursor::new(Vec::new());
    let mut zip = zip::ZipWriter::new(&mut out);
    for name in ["pos1.npy", "pos2.npy", "gt.npy"] {
        zip.raw_copy_file_rename(src.by_index(0).unwrap(), name).unwrap();
    }
    zip.finish().unwrap();
    drop(zip);
    let bytes = out.into_inner();
    assert!(bytes.len() < 4 << 20, "{} bytes", bytes.len());
    let p = write(&d, "bomb.npz", &bytes);
    let start = std::time::Instant::now();
    assert_eq!(io::read_cloud(&p).unwrap().len(), 2);
    // The evaluation reader: three such members, each read as its shape says.
    let mut archive = io::Npz::open(&p).unwrap();
    for name in ["pos1", "pos2", "gt"] {
        assert_eq!(archive.points(&[name]).unwrap().unwrap().points.len(), 2);
    }
    // Inflating 3 GiB takes seconds; the shape's bytes take microseconds.
    assert!(start.elapsed().as_secs_f64() < 1.0, "{:?}: inflated past the shape?", start.elapsed());
}

#[test]
fn npz_shape_beyond_the_caps_is_refused_before_inflating() {
    let d = tempfile::tempdir().unwrap();
    // 60 M rows (720 MB, under the 2 GiB decoded cap) behind 1 MiB of noise, which the
    // compression ratio check cannot tell from real data: refused from the header alone
    // (inflating it first ended in "truncated" after the whole stream was inflated).
    let rows = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (60000000, 3), }", &noise(1 << 20));
    let p = write(&d, "rows.npz", &npz(&[("pos1.npy", rows)]));
    refused(&p, "60000000 points is more than the supported maximum of 50000000");
    let cols = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (10, 100000), }", &noise(1 << 20));
    refused(&write(&d, "cols.npz", &npz(&[("points.npy", cols)])), "100000 columns, more than the 4096 supported");
    let ints = npy_bytes("{'descr': '<i8', 'fortran_order': False, 'shape': (100000, 3), }", &noise(1 << 20));
    refused(&write(&d, "ints.npz", &npz(&[("xyz.npy", ints)])), "expected float32 or float64");
    // The evaluation reader's flags: 60 M of them is more than any cloud.
    let ok = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", &[0; 24]);
    let mask = npy_bytes("{'descr': '|b1', 'fortran_order': False, 'shape': (60000000,), }", &noise(1 << 20));
    let p = write(&d, "mask.npz", &npz(&[("pos1.npy", ok), ("valid_mask1.npy", mask)]));
    let mut archive = io::Npz::open(&p).unwrap();
    assert_eq!(archive.points(&["pos1"]).unwrap().unwrap().points.len(), 2);
    let e = archive.flags("valid_mask1").unwrap_err().to_string();
    names_cause(&e, &p, "60000000 points is more than the supported maximum");
}
