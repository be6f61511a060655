//! Point cloud / pose readers and writers, and weights-file errors, on small
//! files written by the tests themselves.

use std::path::{Path, PathBuf};

use halflow::io::{self, Cloud, PlyLayer};
use halflow::weights::{manifest, standard_metadata, Weights};
use npyz::WriterBuilder;

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn err(path: &Path) -> String {
    io::read_cloud(path).unwrap_err().to_string()
}

/// Three points with intensities, used by every reader test.
const PTS: [[f32; 3]; 3] = [[1.0, 2.0, 3.0], [-4.5, 0.25, 6.0], [7.0, -8.0, 9.5]];
const INT: [f32; 3] = [0.1, 0.5, 0.9];

fn assert_cloud(c: &Cloud, with_intensity: bool) {
    assert_eq!(c.points, PTS);
    if with_intensity {
        assert_eq!(c.intensity.as_deref(), Some(&INT[..]));
    } else {
        assert_eq!(c.intensity, None);
    }
}

fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn kitti_bin_reads_points_and_reflectance() {
    let d = tmp();
    let p = d.path().join("a.bin");
    let flat: Vec<f32> = PTS.iter().zip(INT).flat_map(|(p, i)| [p[0], p[1], p[2], i]).collect();
    io::write_bin_f32(&p, &flat).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), le_bytes(&flat));
    assert_cloud(&io::read_cloud(&p).unwrap(), true);
    // Upper-case extensions work too.
    let q = d.path().join("A.BIN");
    std::fs::copy(&p, &q).unwrap();
    assert_cloud(&io::read_cloud(&q).unwrap(), true);
}

#[test]
fn real_kitti_scan_reads() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rel = "shared/fixtures/kitti-odometry-00/000000.bin";
    let path = [root.join("..").join(rel), root.join("../..").join(rel)].into_iter().find(|p| p.exists()).unwrap();
    let c = io::read_cloud(&path).unwrap();
    assert_eq!(c.len(), 1_994_688 / 16);
    let r = c.intensity.unwrap();
    assert!(r.iter().all(|&v| (0.0..=1.0).contains(&v)));
    assert!(c.points.iter().all(|p| p.iter().all(|v| v.abs() < 200.0)));
}

#[test]
fn bin_errors() {
    let d = tmp();
    let p = d.path().join("a.bin");
    std::fs::write(&p, vec![0u8; 1001]).unwrap();
    assert_eq!(err(&p), format!("{}: size 1001 is not a multiple of 16 bytes", p.display()));
    std::fs::write(&p, b"").unwrap();
    assert_eq!(err(&p), format!("{}: no points (empty point cloud)", p.display()));
    let missing = d.path().join("missing.bin");
    let e = io::read_cloud(&missing).unwrap_err();
    assert!(matches!(e, halflow::Error::Io { .. }));
    assert!(e.to_string().starts_with(&format!("{}: ", missing.display())), "{e}");
    let unknown = d.path().join("a.xyz");
    assert_eq!(
        err(&unknown),
        format!(
            "{}: unknown point cloud extension \"xyz\" (supported: .bin, .npy, .npz, .ply, .pcd, .las, .laz)",
            unknown.display()
        )
    );
}

fn write_npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(path: &Path, shape: &[u64], order: npyz::Order, data: &[T]) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = npyz::WriteOptions::<T>::new()
        .default_dtype()
        .shape(shape)
        .order(order)
        .writer(std::io::BufWriter::new(file))
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
}

#[test]
fn npy_f32_f64_c_and_fortran() {
    let d = tmp();
    let p = d.path().join("a.npy");
    io::write_npy_f32(&p, &PTS).unwrap();
    assert_cloud(&io::read_cloud(&p).unwrap(), false);

    let rows4: Vec<f64> = PTS.iter().zip(INT).flat_map(|(p, i)| [p[0] as f64, p[1] as f64, p[2] as f64, i as f64]).collect();
    write_npy(&p, &[3, 4], npyz::Order::C, &rows4);
    assert_cloud(&io::read_cloud(&p).unwrap(), true);

    // Fortran order: column after column.
    let cols: Vec<f32> = (0..3).flat_map(|j| PTS.iter().map(move |p| p[j])).collect();
    write_npy(&p, &[3, 3], npyz::Order::Fortran, &cols);
    assert_cloud(&io::read_cloud(&p).unwrap(), false);

    write_npy(&p, &[3, 2], npyz::Order::C, &[0f32; 6]);
    assert_eq!(err(&p), format!("{}: array shape [3, 2], expected (N, 3) or (N, >=3)", p.display()));
    write_npy(&p, &[2, 3], npyz::Order::C, &[0i32; 6]);
    assert_eq!(err(&p), format!("{}: dtype '<i4', expected float32 or float64", p.display()));
    write_npy(&p, &[0, 3], npyz::Order::C, &[0f32; 0]);
    assert_eq!(err(&p), format!("{}: no points (empty point cloud)", p.display()));
    std::fs::write(&p, b"not numpy").unwrap();
    assert!(err(&p).contains("not a .npy file"));
}

/// PLY body: a `camera` element (with a list) before the vertices so the
/// reader must skip by type; vertex properties of mixed types.
const PLY_HEAD: &str = "element camera 1\nproperty float f\nproperty list uchar int ids\n\
element vertex 3\nproperty double x\nproperty uchar red\nproperty float y\nproperty short s\n\
property double z\nproperty float intensity\nproperty int i\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn ply_ascii_and_binary() {
    let d = tmp();
    let p = d.path().join("a.ply");
    let mut text = format!("ply\nformat ascii 1.0\ncomment test\n{PLY_HEAD}2.5 3 7 8 9\n");
    for (pt, i) in PTS.iter().zip(INT) {
        text += &format!("{} 200 {} -3 {} {} 70000\n", pt[0], pt[1], pt[2], i);
    }
    text += "3 0 1 2\n";
    std::fs::write(&p, &text).unwrap();
    assert_cloud(&io::read_cloud(&p).unwrap(), true);

    let mut bin = format!("ply\nformat binary_little_endian 1.0\n{PLY_HEAD}").into_bytes();
    bin.extend(2.5f32.to_le_bytes());
    bin.push(2);
    bin.extend(7i32.to_le_bytes());
    bin.extend(8i32.to_le_bytes());
    for (pt, i) in PTS.iter().zip(INT) {
        bin.extend((pt[0] as f64).to_le_bytes());
        bin.push(200);
        bin.extend(pt[1].to_le_bytes());
        bin.extend((-3i16).to_le_bytes());
        bin.extend((pt[2] as f64).to_le_bytes());
        bin.extend(i.to_le_bytes());
        bin.extend(70000i32.to_le_bytes());
    }
    bin.push(3);
    for k in 0..3i32 {
        bin.extend(k.to_le_bytes());
    }
    std::fs::write(&p, &bin).unwrap();
    assert_cloud(&io::read_cloud(&p).unwrap(), true);

    bin.truncate(bin.len() - 13 - 5);
    std::fs::write(&p, &bin).unwrap();
    assert!(err(&p).contains("binary vertex data is truncated"), "{}", err(&p));
}

#[test]
fn ply_writer_round_trips_and_errors() {
    let d = tmp();
    let p = d.path().join("out.ply");
    let colors = [[255, 0, 0], [0, 255, 0], [0, 0, 255]];
    let more = [[0.5f32, 0.5, 0.5]];
    let layers = [
        PlyLayer { points: &PTS, colors: &colors, labels: None },
        PlyLayer { points: &more, colors: &[[9, 9, 9]], labels: None },
    ];
    io::write_ply(&p, &layers).unwrap();
    let c = io::read_cloud(&p).unwrap();
    assert_eq!(c.points[..3], PTS);
    assert_eq!(c.points[3], more[0]);
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(&bytes[bytes.len() - 3..], &[9, 9, 9]);
    assert!(io::write_ply(&p, &[PlyLayer { points: &PTS, colors: &colors[..1], labels: None }]).is_err());

    std::fs::write(&p, "ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n").unwrap();
    assert!(err(&p).ends_with("PLY format binary_middle_endian is not supported"));
    std::fs::write(
        &p,
        "ply\nformat ascii 1.0\nelement vertex 60000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .unwrap();
    assert_eq!(err(&p), format!("{}: 60000000 points is more than the supported maximum of 50000000", p.display()));
    std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n").unwrap();
    assert!(err(&p).ends_with("vertex element has no x, y, z properties"));
    std::fs::write(&p, "").unwrap();
    assert_eq!(err(&p), format!("{}: empty file", p.display()));
}

const PCD_HEAD: &str = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n\
FIELDS normal x y z intensity\nSIZE 4 4 8 4 4\nTYPE F F F F F\nCOUNT 3 1 1 1 1\n\
WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";

#[test]
fn pcd_ascii_and_binary() {
    let d = tmp();
    let p = d.path().join("a.pcd");
    let mut text = format!("{PCD_HEAD}DATA ascii\n");
    for (pt, i) in PTS.iter().zip(INT) {
        text += &format!("0 0 1 {} {} {} {}\n", pt[0], pt[1], pt[2], i);
    }
    std::fs::write(&p, &text).unwrap();
    assert_cloud(&io::read_cloud(&p).unwrap(), true);

    let mut bin = format!("{PCD_HEAD}DATA binary\n").into_bytes();
    for (pt, i) in PTS.iter().zip(INT) {
        bin.extend(le_bytes(&[0.0, 0.0, 1.0, pt[0]]));
        bin.extend((pt[1] as f64).to_le_bytes());
        bin.extend(le_bytes(&[pt[2], i]));
    }
    std::fs::write(&p, &bin).unwrap();
    assert_cloud(&io::read_cloud(&p).unwrap(), true);

    std::fs::write(&p, &bin[..bin.len() - 1]).unwrap();
    assert!(err(&p).contains("binary data is truncated"));
    std::fs::write(&p, format!("{PCD_HEAD}DATA binary_compressed\n")).unwrap();
    assert_eq!(err(&p), format!("{}: binary_compressed data is truncated (no size words)", p.display()));
    std::fs::write(&p, PCD_HEAD.replace("POINTS 3", "POINTS 0") + "DATA ascii\n").unwrap();
    assert_eq!(err(&p), format!("{}: no points (POINTS 0)", p.display()));
    std::fs::write(&p, PCD_HEAD.replace("x y z", "a b c") + "DATA ascii\n").unwrap();
    assert!(err(&p).ends_with("FIELDS has no x y z"));
}

#[test]
fn non_finite_points_are_counted_and_dropped() {
    let mut c = Cloud {
        points: vec![[1.0, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [4.0, 5.0, 6.0], [0.0, f32::INFINITY, 0.0]],
        intensity: Some(vec![0.1, 0.2, 0.3, 0.4]),
    };
    assert_eq!(io::drop_non_finite(&mut c), 2);
    assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(c.intensity, Some(vec![0.1, 0.3]));
    assert_eq!(io::drop_non_finite(&mut c), 0);
}

#[test]
fn writers_are_atomic_and_name_the_path() {
    let d = tmp();
    let bad = d.path().join("no-such-dir").join("flow.npy");
    let e = io::write_npy_f32(&bad, &PTS).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}: ", bad.display())), "{e}");
    assert_eq!(e.lines().count(), 1);
    assert!(!bad.exists());

    // A writer that fails midway leaves the old file and no temp file behind.
    let out = d.path().join("keep.txt");
    std::fs::write(&out, "old").unwrap();
    let r = io::atomic_write(&out, |w| {
        w.write_all(b"partial")?;
        Err(std::io::Error::other("disk full"))
    });
    assert_eq!(r.unwrap_err().to_string(), format!("{}: disk full", out.display()));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "old");
    let names: Vec<PathBuf> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(names, vec![out.clone()]);
}

#[test]
fn poses_round_trip_and_errors() {
    let d = tmp();
    let p = d.path().join("poses.txt");
    let a = [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, -2.0 / 3.0], [0.0, 0.0, 1.0, 1e-17], [0.0, 0.0, 0.0, 1.0]];
    let mut b = a;
    b[0][3] = std::f64::consts::PI; // a translation: the rotation must stay one
    io::write_poses(&p, &[a, b]).unwrap();
    assert_eq!(io::read_poses(&p).unwrap(), vec![a, b]);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.starts_with("1.0000000000000000e+00 0.0000000000000000e+00"), "{text}");

    std::fs::write(&p, "1 0 0 0 0 1 0 0 0 0 1 0\n\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
    assert_eq!(io::read_poses(&p).unwrap_err().to_string(), format!("{}: line 3: expected 12 numbers, found 11", p.display()));
    std::fs::write(&p, "1 0 0 0 0 1 0 0 0 0 1 x\n").unwrap();
    assert!(io::read_poses(&p).unwrap_err().to_string().ends_with("line 1: bad number \"x\""));
}

#[test]
fn calib_tr_from_both_key_spellings() {
    let d = tmp();
    let p = d.path().join("calib.txt");
    let nums = "0 -1 0 0.1 0 0 -1 0.2 1 0 0 0.3";
    std::fs::write(&p, format!("P0: 1 2 3 4 5 6 7 8 9 10 11 12\nTr: {nums}\n")).unwrap();
    let tr = io::read_calib_tr(&p).unwrap();
    assert_eq!(tr, [[0.0, -1.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.2], [1.0, 0.0, 0.0, 0.3], [0.0, 0.0, 0.0, 1.0]]);
    assert_eq!(io::read_calib_matrix(&p, "P0").unwrap()[11], 12.0);
    std::fs::write(&p, format!("R0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: {nums}\n")).unwrap();
    assert_eq!(io::read_calib_tr(&p).unwrap(), tr);
    assert_eq!(io::read_calib_matrix(&p, "R0_rect").unwrap().len(), 9);
    std::fs::write(&p, "P0: 1 2\n").unwrap();
    assert_eq!(io::read_calib_tr(&p).unwrap_err().to_string(), format!("{}: no Tr: or Tr_velo_to_cam: line", p.display()));
    assert!(io::read_calib_matrix(&p, "P2").unwrap_err().to_string().ends_with("no P2: line"));
}

/// Writes a safetensors file of `tensors` (name, shape, dtype, bytes) with standard metadata.
fn write_st(path: &Path, tensors: &[(String, Vec<usize>, safetensors::Dtype, Vec<u8>)]) {
    let views = tensors.iter().map(|(n, s, d, b)| (n.clone(), safetensors::tensor::TensorView::new(*d, s.clone(), b).unwrap()));
    let meta = standard_metadata("test").into_iter().collect();
    std::fs::write(path, safetensors::serialize(views, Some(meta)).unwrap()).unwrap();
}

/// Every manifest tensor of `Weights::random(0)` as safetensors parts.
fn random_parts() -> Vec<(String, Vec<usize>, safetensors::Dtype, Vec<u8>)> {
    let w = Weights::random(0);
    manifest()
        .tensors
        .iter()
        .map(|t| (t.name.clone(), t.shape.clone(), safetensors::Dtype::F32, le_bytes(&w.get(&t.name).data)))
        .collect()
}

#[test]
fn weights_file_errors_name_the_first_mismatch() {
    let d = tmp();
    let p = d.path().join("w.safetensors");
    let load_err = |p: &Path| Weights::load(p).unwrap_err().to_string();
    let prefix = format!("weights: {}: ", p.display());

    std::fs::write(&p, b"definitely not safetensors").unwrap();
    assert!(load_err(&p).starts_with(&format!("{prefix}not a safetensors file (")), "{}", load_err(&p));

    let mut parts = random_parts();
    parts.retain(|t| t.0 != "sa1.layer0.conv0.weight");
    write_st(&p, &parts);
    assert_eq!(load_err(&p), format!("{prefix}missing tensor sa1.layer0.conv0.weight"));

    let mut parts = random_parts();
    let t = parts.iter_mut().find(|t| t.0 == "sa1.layer0.conv0.weight").unwrap();
    t.1 = vec![6, 17];
    t.3 = vec![0; 6 * 17 * 4];
    write_st(&p, &parts);
    assert_eq!(load_err(&p), format!("{prefix}sa1.layer0.conv0.weight has shape [6, 17], expected [6, 16]"));

    let mut parts = random_parts();
    let t = parts.iter_mut().find(|t| t.0 == "fc1.bias").unwrap();
    t.2 = safetensors::Dtype::F16;
    t.3.truncate(t.3.len() / 2);
    write_st(&p, &parts);
    assert_eq!(load_err(&p), format!("{prefix}fc1.bias has dtype F16, expected F32"));

    let mut parts = random_parts();
    parts.push(("zz.extra".into(), vec![1], safetensors::Dtype::F32, vec![0; 4]));
    write_st(&p, &parts);
    assert_eq!(load_err(&p), format!("{prefix}unknown tensor zz.extra (not in the manifest)"));

    let missing = d.path().join("none.safetensors");
    assert!(matches!(Weights::load(&missing), Err(halflow::Error::Io { .. })));

    write_st(&p, &random_parts());
    let w = Weights::load(&p).unwrap();
    assert_eq!(w.get("fc1.bias"), Weights::random(0).get("fc1.bias"));
}
