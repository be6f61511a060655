//! Georeferenced coordinates through the engine: the flow of a pair in UTM
//! coordinates equals the flow of the same pair already at the origin.
//! (Needs the GPU engine; runs on lavapipe.)

use std::path::Path;

use halflow::io;
use halflow::scan_flow::{dense_flow, Region};
use halflow::{Engine, EngineOptions, Preset};

fn write_f64(path: &Path, rows: &[[f64; 3]]) {
    use npyz::WriterBuilder;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w =
        npyz::WriteOptions::<f64>::new().default_dtype().shape(&[rows.len() as u64, 3]).writer(&mut out).begin_nd().unwrap();
    w.extend(rows.iter().flatten().copied()).unwrap();
    w.finish().unwrap();
}

fn max_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter().zip(b).flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs())).fold(0.0, f32::max)
}

#[test]
fn utm_pair_flow_equals_origin_pair_flow() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rel = "shared/fixtures/peer-formats/pdal-autzen-utm.las";
    let las = [root.join("..").join(rel), root.join("../..").join(rel)].into_iter().find(|p| p.exists()).unwrap();
    let pc1 = io::read_cloud_f64(&las).unwrap().points;
    // PC2: PC1 moved by a small rigid motion (a 3 mrad yaw about the first point and a shift).
    let (c, s) = (0.003f64.cos(), 0.003f64.sin());
    let o = pc1[0];
    let pc2: Vec<[f64; 3]> = pc1
        .iter()
        .map(|p| {
            let (x, y) = (p[0] - o[0], p[1] - o[1]);
            [o[0] + c * x - s * y + 0.4, o[1] + s * x + c * y - 0.25, p[2] + 0.05]
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let (u1, u2) = (dir.path().join("utm1.npy"), dir.path().join("utm2.npy"));
    write_f64(&u1, &pc1);
    write_f64(&u2, &pc2);
    let utm = io::read_pair_local(&u1, &u2).unwrap();
    assert!(utm.shifted());
    // The same pair moved to the origin in float64 by the test: read as it is (no shift).
    let at_origin = |rows: &[[f64; 3]]| rows.iter().map(|p| [0, 1, 2].map(|k| p[k] - utm.origin[k])).collect::<Vec<_>>();
    let (l1, l2) = (dir.path().join("local1.npy"), dir.path().join("local2.npy"));
    write_f64(&l1, &at_origin(&pc1));
    write_f64(&l2, &at_origin(&pc2));
    let local = io::read_pair_local(&l1, &l2).unwrap();
    assert!(!local.shifted());

    let weights = halflow::default_weights();
    let engine = Engine::new(&weights, &EngineOptions { preset: Preset::parse("4096").unwrap(), ..Default::default() }).unwrap();
    let flow = |a: &[[f32; 3]], b: &[[f32; 3]]| dense_flow(&engine, a, b, Region::ALL, 1, 7).unwrap().flow;
    let f_utm = flow(&utm.pc1.points, &utm.pc2.points);
    let f_local = flow(&local.pc1.points, &local.pc2.points);
    assert_eq!(f_utm.len(), pc1.len());
    assert!(f_utm.iter().flatten().all(|v| v.is_finite()));
    let d = max_diff(&f_utm, &f_local);
    assert!(d <= 1e-4, "UTM and origin flows differ by {d} m");
    // Without the shift (float32 straight from the file, 0.5 m grid) the flow is not the same.
    let (r1, r2) = (io::read_cloud(&u1).unwrap(), io::read_cloud(&u2).unwrap());
    let d_naive = max_diff(&flow(&r1.points, &r2.points), &f_local);
    assert!(d_naive > 1e-2, "float32 UTM input gave the same flow ({d_naive} m): the test would not see a missing shift");
}
