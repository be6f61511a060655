//! The model graph on the CPU executor (the kernels' CPU references) against
//! the authors' graph outputs (official-graph-ft3d): checks the model's
//! wiring independently of every GPU kernel.
use std::collections::HashMap;

use halflow::graph::cpu;
use halflow::model::{build, Preset};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/fixtures/official-graph-ft3d");

fn npy(path: &str) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    npyz::NpyFile::new(&bytes[..]).unwrap().into_vec::<f32>().unwrap()
}

#[test]
fn cpu_graph_matches_official() {
    let w = halflow::weights::convert_checkpoint(std::path::Path::new(&format!("{DIR}/weights-tfnames.safetensors"))).unwrap();
    let graph = build(Preset::FT3D, &w).unwrap();
    let (p1, p2) = (npy(&format!("{DIR}/pc1.npy")), npy(&format!("{DIR}/pc2.npy")));
    // The released graph's centroid: a sequential f32 sum divided by N.
    let mut c = [0f32; 3];
    for p in p1.chunks(3) {
        for d in 0..3 {
            c[d] += p[d];
        }
    }
    let c: Vec<f32> = c.iter().map(|v| v / 8192.0).collect();
    let centre = |v: &[f32]| -> Vec<f32> { v.chunks(3).flat_map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]).collect() };
    let (q1, q2) = (centre(&p1), centre(&p2));
    let xyz: Vec<f32> = q1.iter().chain(&q2).copied().collect();
    let centres0: Vec<f32> = q1[..2048 * 3].iter().chain(&q2[..2048 * 3]).copied().collect();
    let inputs = HashMap::from([("xyz".to_string(), xyz), ("centres0".to_string(), centres0)]);
    let t = std::time::Instant::now();
    let out = cpu::run(&graph, &inputs).unwrap();
    eprintln!("cpu graph: {:?}, {} ops", t.elapsed(), graph.ops.len());
    let file = std::fs::File::open(format!("{DIR}/expected.npz")).unwrap();
    let mut npz = npyz::npz::NpzArchive::new(std::io::BufReader::new(file)).unwrap();
    for (ours, theirs) in [
        ("fps.pc1.l1", "fps_idx.sa1.layer1"),
        ("fps.pc1.l2", "fps_idx.sa1.layer2"),
        ("fps.pc2.l1", "fps_idx.sa1.layer1.pc2"),
        ("fps.pc2.l2", "fps_idx.sa1.layer2.pc2"),
        ("fps.pc2.l3", "fps_idx.sa1.layer3.pc2"),
        ("fps.l3_flow", "fps_idx.layer3_flow"),
        ("fps.l4", "fps_idx.layer4"),
    ] {
        let want: Vec<i32> = npz.by_name(theirs).unwrap().unwrap().into_vec().unwrap();
        let got: Vec<i32> = out[ours].u32().iter().map(|&v| v as i32).collect();
        let same = want.iter().zip(&got).filter(|(a, b)| a == b).count();
        eprintln!("{ours}: {same}/{} equal", want.len());
        assert_eq!(got, want, "{ours}");
    }
    for name in ["flow_l3", "flow_l2", "flow_l1", "flow_l0"] {
        let want: Vec<f32> = npz.by_name(name).unwrap().unwrap().into_vec().unwrap();
        let got = out[name].f32();
        let err: Vec<f32> = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).collect();
        let max = err.iter().copied().fold(0.0, f32::max);
        let mean = err.iter().sum::<f32>() / err.len() as f32;
        let mag = want.iter().map(|v| v.abs()).sum::<f32>() / want.len() as f32;
        eprintln!("{name}: max {max:.3e} mean {mean:.3e} (mean |flow| {mag:.3e})");
        assert!(max < 1e-3, "{name}: max error {max}");
    }
}
