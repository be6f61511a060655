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
    // A header claiming 3.3 GB of float64 (a tiny member): refused before inflating the data.
    let bomb = npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (137500000, 3), }", &[0; 4096]);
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
