//! The model graph on the CPU executor (the kernels' CPU references) against
//! the authors' graph outputs (official-graph-ft3d): checks the model's
//! wiring independently of every GPU kernel.
use std::collections::HashMap;

use halflow::graph::cpu;
use halflow::model::{build, Preset};
use halflow::prepare::{centred, centroid};

mod common;
use common::{official_case, official_weights, rows3, OFFICIAL_FPS};

#[test]
fn cpu_graph_matches_official() {
    let graph = build(Preset::FT3D, &official_weights()).unwrap();
    let case = official_case();
    let (p1, p2) = (rows3(&case["pc1"]), rows3(&case["pc2"]));
    let c = centroid(&p1);
    assert_eq!(&c[..], &case["center"][..], "centroid differs from the released graph's");
    let (q1, q2) = (centred(&p1, c), centred(&p2, c));
    let xyz: Vec<f32> = q1.iter().chain(&q2).copied().collect();
    let centres0: Vec<f32> = q1[..2048 * 3].iter().chain(&q2[..2048 * 3]).copied().collect();
    let inputs = HashMap::from([("xyz".to_string(), xyz), ("centres0".to_string(), centres0)]);
    let t = std::time::Instant::now();
    let out = cpu::run(&graph, &inputs).unwrap();
    eprintln!("cpu graph: {:?}, {} ops", t.elapsed(), graph.ops.len());
    for (ours, theirs) in OFFICIAL_FPS {
        let got: Vec<f32> = out[ours].u32().iter().map(|&v| v as f32).collect();
        assert_eq!(got, case[theirs], "{ours}");
    }
    for name in ["flow_l3", "flow_l2", "flow_l1", "flow_l0"] {
        let want = &case[name];
        let got = out[name].f32();
        let err: Vec<f32> = got.iter().zip(want).map(|(a, b)| (a - b).abs()).collect();
        let max = err.iter().copied().fold(0.0, f32::max);
        let mean = err.iter().sum::<f32>() / err.len() as f32;
        eprintln!("{name}: max {max:.3e} mean {mean:.3e}");
        assert!(max < 1e-3, "{name}: max error {max}");
    }
}
