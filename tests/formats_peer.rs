//! Files written by other tools (`../shared/fixtures/peer-formats/`, README
//! there): each read with the reference count and first point given there
//! (read with pypcd4 / laspy by whoever collected them).

use std::path::{Path, PathBuf};

use halflow::io;

fn peer(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rel = Path::new("shared/fixtures/peer-formats").join(name);
    [root.join("..").join(&rel), root.join("../..").join(&rel)]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| panic!("fixture {name} missing"))
}

/// Reads in float64 and checks the count and the first point to the
/// README's printed precision (`tol`).
fn check(name: &str, count: usize, first: [f64; 3], tol: f64) -> io::Cloud64 {
    let c = io::read_cloud_f64(&peer(name)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.points.len(), count, "{name}");
    for k in 0..3 {
        assert!((c.points[0][k] - first[k]).abs() <= tol, "{name}: first point {:?}, README {first:?}", c.points[0]);
    }
    c
}

#[test]
fn pcl_binary_compressed() {
    let c = check("pcl-car6.pcd", 10_031, [-36.64, -61.93, -6.34], 0.005);
    assert!(c.points.iter().flatten().all(|v| v.is_finite()));
    check("pcl-milk_color.pcd", 13_704, [-0.1316, -0.2095, 0.772], 0.00005);
}

#[test]
fn pdal_upper_case_fields_and_utm_doubles() {
    let c = check("pdal-autzen-utm.pcd", 1_065, [494428.61, 4877455.58, 131.57], 0.005);
    // Float64 kept: the centimetres of a 4.9e6 m northing survive (float32 would be on a 0.5 m grid).
    assert!(c.points.iter().any(|p| (p[1] * 2.0).fract().abs() > 0.01));
    check("pdal-utm17_space.pcd", 10, [289814.15625, 4320978.5, 170.76], 0.005);
}

#[test]
fn ply_big_endian_with_faces() {
    let path = peer("happly-platonic_shelf_big_endian.ply");
    let c = io::read_cloud_f64(&path).unwrap();
    assert_eq!(c.points.len(), 50);
    assert!(c.points.iter().flatten().all(|v| v.is_finite() && v.abs() < 1e3));
    // The same first vertex in float32 (the ordinary reader).
    let f = io::read_cloud(&path).unwrap();
    assert_eq!(f.points[0], c.points[0].map(|v| v as f32));
}

#[test]
fn las_and_laz() {
    let las = check("pdal-simple.las", 1_065, [637012.24, 849028.31, 431.66], 0.005);
    let laz = check("pdal-simple.laz", 1_065, [637012.24, 849028.31, 431.66], 0.005);
    assert_eq!(las, laz, "the LASzip file holds the same points");
    check("pdal-autzen-utm.las", 1_065, [494428.61, 4877455.58, 131.57], 0.005);
}

#[test]
fn autzen_pcd_and_las_agree() {
    // Two writers, one data set: PDAL's PCD (float64 fields) and LAS (scaled integers).
    let pcd = io::read_cloud_f64(&peer("pdal-autzen-utm.pcd")).unwrap();
    let las = io::read_cloud_f64(&peer("pdal-autzen-utm.las")).unwrap();
    assert_eq!(pcd.points.len(), las.points.len());
    let worst =
        pcd.points.iter().zip(&las.points).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
    assert!(worst < 0.01, "largest difference {worst} m");
}

#[test]
fn utm_pair_moves_to_a_local_origin() {
    let p = peer("pdal-autzen-utm.las");
    let pair = io::read_pair_local(&p, &p).unwrap();
    assert!(pair.shifted());
    let exact = io::read_cloud_f64(&p).unwrap();
    // Local float32 points plus the float64 origin give back the file's coordinates to well under a millimetre.
    for (q, e) in pair.pc1.points.iter().zip(&exact.points) {
        for k in 0..3 {
            assert!((q[k] as f64 + pair.origin[k] - e[k]).abs() < 1e-4);
        }
    }
    // A scan near the origin is left alone.
    let near = peer("pcl-car6.pcd");
    let pair = io::read_pair_local(&near, &near).unwrap();
    assert!(!pair.shifted());
    assert_eq!(pair.pc1, io::read_cloud(&near).unwrap());
}
