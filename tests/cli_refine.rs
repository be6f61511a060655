//! `halflow flow` with the refinement (the default) and without it, on the
//! shipped KITTI pair: every point gets flow, the labels and the JSON
//! sidecar are written beside it, `--refine off` is the network's flow alone.

use std::path::{Path, PathBuf};
use std::process::Command;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/kitti-00").join(name)
}

fn flow(out: &Path, extra: &[&str]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_halflow"))
        .arg("flow")
        .args([data("000000.bin"), data("000001.bin")])
        .arg("-o")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn rows(path: &Path) -> Vec<[f32; 3]> {
    let v: Vec<f32> = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap().into_vec().unwrap();
    v.chunks_exact(3).map(|r| [r[0], r[1], r[2]]).collect()
}

#[test]
fn refined_flow_covers_every_point_with_labels_and_the_ego_motion() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flow.npy");
    let o = flow(&out, &["--viz", dir.path().join("flow.png").to_str().unwrap()]);
    let flow = rows(&out);
    let n = std::fs::metadata(data("000000.bin")).unwrap().len() as usize / 16;
    assert_eq!(flow.len(), n);
    assert!(flow.iter().all(|f| f.iter().all(|v| v.is_finite())), "every finite point gets flow");
    let labels: Vec<u8> =
        npyz::NpyFile::new(std::fs::File::open(dir.path().join("flow.labels.npy")).unwrap()).unwrap().into_vec().unwrap();
    assert_eq!(labels.len(), n);
    assert!(labels.iter().all(|l| *l <= 2));
    assert!(labels.iter().filter(|l| **l == 0).count() > n * 9 / 10, "mostly static");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("flow.json")).unwrap()).unwrap();
    assert_eq!(j["ego_source"], "registration");
    // Velodyne frame: the car drives 0.69 m forward, so static points come 0.69 m closer.
    let tx = j["ego_motion"][0][3].as_f64().unwrap();
    assert!((tx + 0.69).abs() < 0.03, "{tx}");
    assert!(j["objects"].is_array());
    assert_eq!(j["labels"]["static"].as_u64().unwrap() as usize, labels.iter().filter(|l| **l == 0).count());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("refined in") && err.contains("flow.labels.npy") && err.contains("flow.json"), "{err}");
}

#[test]
fn refine_off_is_the_networks_flow_alone_and_writes_no_sidecars() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("net.npy");
    flow(&out, &["--refine", "off"]);
    let off = rows(&out);
    assert!(!dir.path().join("net.labels.npy").exists() && !dir.path().join("net.json").exists());
    let finite = off.iter().filter(|f| f[0].is_finite()).count();
    assert!(finite > 20_000 && finite < off.len() / 2, "the network's region only: {finite}");
    // The same bytes as the library's network-only scan flow.
    let engine = halflow::Engine::new(&halflow::default_weights(), &Default::default()).unwrap();
    let read = |f: &str| halflow::io::read_cloud(&data(f)).unwrap().points;
    let opts = halflow::scan_pipeline::ScanFlowOptions::default().network_only();
    let lib = halflow::scan_pipeline::scan_flow(&engine, &read("000000.bin"), &read("000001.bin"), &opts).unwrap();
    assert!(lib.labels.is_none() && lib.refined.is_none());
    let bits = |v: &[[f32; 3]]| v.iter().map(|f| f.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&off), bits(&lib.flow));
}

#[test]
fn a_ply_output_carries_the_labels() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flow.ply");
    flow(&out, &[]);
    let bytes = std::fs::read(&out).unwrap();
    let header = String::from_utf8_lossy(&bytes[..400.min(bytes.len())]);
    assert!(header.contains("property uchar label"), "{header}");
    let cloud = halflow::io::read_cloud(&out).unwrap();
    let n = std::fs::metadata(data("000000.bin")).unwrap().len() as usize / 16;
    assert_eq!(cloud.points.len(), n, "every point moved by its flow");
}
