//! Shared by the test binaries that read the authors' official-graph case.
#![allow(dead_code)]

use std::collections::HashMap;

pub const OFFICIAL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/fixtures/official-graph-ft3d");

/// Our FPS output names and the official case's.
pub const OFFICIAL_FPS: [(&str, &str); 7] = [
    ("fps.pc1.l1", "fps_idx.sa1.layer1"),
    ("fps.pc1.l2", "fps_idx.sa1.layer2"),
    ("fps.pc2.l1", "fps_idx.sa1.layer1.pc2"),
    ("fps.pc2.l2", "fps_idx.sa1.layer2.pc2"),
    ("fps.pc2.l3", "fps_idx.sa1.layer3.pc2"),
    ("fps.l3_flow", "fps_idx.layer3_flow"),
    ("fps.l4", "fps_idx.layer4"),
];

pub fn npy_f32(path: &str) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    npyz::NpyFile::new(&bytes[..]).unwrap().into_vec::<f32>().unwrap()
}

/// `pc1`, `pc2` and every array of `expected.npz` (indices as f32), flattened.
pub fn official_case() -> HashMap<String, Vec<f32>> {
    let mut case = HashMap::from([
        ("pc1".to_string(), npy_f32(&format!("{OFFICIAL}/pc1.npy"))),
        ("pc2".to_string(), npy_f32(&format!("{OFFICIAL}/pc2.npy"))),
    ]);
    let file = std::fs::File::open(format!("{OFFICIAL}/expected.npz")).unwrap();
    let mut npz = npyz::npz::NpzArchive::new(std::io::BufReader::new(file)).unwrap();
    let names: Vec<String> = npz.array_names().map(|s| s.to_string()).collect();
    for name in names {
        let arr = npz.by_name(&name).unwrap().unwrap();
        let v: Vec<f32> = if name.starts_with("fps_idx") {
            arr.into_vec::<i32>().unwrap().into_iter().map(|x| x as f32).collect()
        } else {
            arr.into_vec::<f32>().unwrap()
        };
        case.insert(name, v);
    }
    case
}

/// The official case's weights, converted from TF names to ours.
pub fn official_weights() -> halflow::Weights {
    halflow::weights::convert_checkpoint(std::path::Path::new(&format!("{OFFICIAL}/weights-tfnames.safetensors"))).unwrap()
}

pub fn rows3(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}
