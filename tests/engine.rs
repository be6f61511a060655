//! The whole network on the GPU (lavapipe in CI) against golden outputs:
//! the Python float64 reference (tests/golden, synthetic weights seed 1) and
//! the authors' own TF graph (../shared/fixtures/official-graph-ft3d).
//! One device for the binary; each test builds its own engine on it.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use halflow::gpu::{Gpu, GpuOptions};
use halflow::{Engine, FlowOptions, Preset, Sampling, Weights};

mod common;
use common::rows3;

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden");

/// Engines need their own `Gpu` (they own it); tests run one engine at a
/// time so lavapipe's two cores are not oversubscribed.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

fn gpu() -> Gpu {
    Gpu::new(&GpuOptions { timeout: std::time::Duration::from_secs(600), ..Default::default() })
        .expect("a GPU adapter (lavapipe)")
}

fn synthetic_weights() -> &'static Weights {
    static W: OnceLock<Weights> = OnceLock::new();
    W.get_or_init(|| Weights::random(1))
}

/// Tensors of a golden safetensors file as f32 (I32 indices converted).
fn load_golden(path: &str) -> HashMap<String, Vec<f32>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .map(|(name, v)| {
            let data = match v.dtype() {
                safetensors::Dtype::F32 => bytemuck::pod_collect_to_vec::<u8, f32>(v.data()),
                safetensors::Dtype::I32 => {
                    bytemuck::pod_collect_to_vec::<u8, i32>(v.data()).into_iter().map(|x| x as f32).collect()
                }
                d => panic!("{name}: dtype {d:?}"),
            };
            (name.to_string(), data)
        })
        .collect()
}

struct Err {
    max: f32,
    mean: f32,
    share_within_1e4: f64,
}

fn compare(got: &[f32], want: &[f32]) -> Err {
    assert_eq!(got.len(), want.len());
    let d: Vec<f32> = got.iter().zip(want).map(|(a, b)| (a - b).abs()).collect();
    // Per point (3 values) for the share.
    let within = d.chunks(3).filter(|p| p.iter().all(|&e| e <= 1e-4)).count();
    Err {
        max: d.iter().copied().fold(0.0, f32::max),
        mean: d.iter().sum::<f32>() / d.len() as f32,
        share_within_1e4: within as f64 / (d.len() / 3) as f64,
    }
}

/// Runs the engine "as given" on a golden case and checks FPS lists and flows.
fn check_case(
    engine: &Engine,
    golden: &HashMap<String, Vec<f32>>,
    fps_names: &[(&str, &str)],
    flows: &[(&str, &str)],
    all_within: f32,
) {
    let (pc1, pc2) = (rows3(&golden["pc1"]), rows3(&golden["pc2"]));
    let (xyz, centres0, _, center) = engine.prepare(&pc1, &pc2, Sampling::AsGiven).unwrap();
    if let Some(c) = golden.get("center") {
        assert_eq!(&center[..], &c[..], "centroid differs from the reference's");
    }
    let names: Vec<&str> = fps_names.iter().map(|p| p.0).chain(flows.iter().map(|p| p.0)).collect();
    let out = engine.run_raw(&xyz, &centres0, &names).unwrap();
    for (ours, theirs) in fps_names {
        let got: Vec<f32> = out[*ours].u32().unwrap().iter().map(|&v| v as f32).collect();
        assert_eq!(got, golden[*theirs], "FPS list {ours} differs");
    }
    for (ours, theirs) in flows {
        let e = compare(out[*ours].f32().unwrap(), &golden[*theirs]);
        eprintln!(
            "{ours}: max {:.3e} m, mean {:.3e} m, {:.2}% of points within 1e-4 m",
            e.max,
            e.mean,
            100.0 * e.share_within_1e4
        );
        assert!(e.share_within_1e4 >= 0.999, "{ours}: only {:.3}% within 1e-4 m", 100.0 * e.share_within_1e4);
        assert!(e.max <= all_within, "{ours}: max error {} > {all_within}", e.max);
    }
}

const FLOWS: [(&str, &str); 4] = [("flow_l0", "flow_l0"), ("flow_l1", "flow_l1"), ("flow_l2", "flow_l2"), ("flow_l3", "flow_l3")];
const FPS: [(&str, &str); 7] = [
    ("fps.pc1.l1", "fps.pc1.l1"),
    ("fps.pc1.l2", "fps.pc1.l2"),
    ("fps.pc2.l1", "fps.pc2.l1"),
    ("fps.pc2.l2", "fps.pc2.l2"),
    ("fps.pc2.l3", "fps.pc2.l3"),
    ("fps.l3_flow", "fps.l3_flow"),
    ("fps.l4", "fps.l4"),
];

#[test]
fn small_preset_matches_python_reference() {
    let _s = serial();
    let golden = load_golden(&format!("{GOLDEN}/small.safetensors"));
    let engine = Engine::with_gpu(gpu(), synthetic_weights(), Preset::custom(4096).unwrap()).unwrap();
    check_case(&engine, &golden, &FPS, &FLOWS, 1e-3);
}

/// Every intermediate the golden file holds, on the debug graph: where a
/// flow mismatch would start.
#[test]
fn ft3d_intermediates_match_python_reference() {
    let _s = serial();
    let golden = load_golden(&format!("{GOLDEN}/ft3d.safetensors"));
    let engine = Engine::with_gpu_debug(gpu(), synthetic_weights(), Preset::FT3D).unwrap();
    let (pc1, pc2) = (rows3(&golden["pc1"]), rows3(&golden["pc2"]));
    let (xyz, centres0, _, _) = engine.prepare(&pc1, &pc2, Sampling::AsGiven).unwrap();
    let names = [
        "feat.pc1.l0",
        "feat.pc2.l0",
        "feat.pc1.l1",
        "feat.pc2.l1",
        "feat.pc1.l2",
        "feat.pc2.l2",
        "feat.pc2.l3",
        "emb_l2",
        "feat_l3",
        "feat_l4",
        "up_l3",
        "cv_l3",
        "fine_l3",
        "up_l2",
        "cv_l2",
        "fine_l2",
        "up_l1",
        "cv_l1",
        "fine_l1",
    ];
    let out = engine.run_raw(&xyz, &centres0, &names).unwrap();
    for name in names {
        let want = &golden[name];
        let got = out[name].f32().unwrap();
        assert_eq!(got.len(), want.len(), "{name}");
        let scale = want.iter().map(|v| v.abs()).fold(0.0f32, f32::max).max(1.0);
        let max = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        eprintln!("{name}: max abs error {max:.3e} (max |value| {scale:.2})");
        assert!(max <= 1e-4 * scale, "{name}: max error {max} for values up to {scale}");
    }
}

#[test]
fn ft3d_preset_matches_python_reference_and_repeats_bit_exactly() {
    let _s = serial();
    let golden = load_golden(&format!("{GOLDEN}/ft3d.safetensors"));
    let engine = Engine::with_gpu(gpu(), synthetic_weights(), Preset::FT3D).unwrap();
    check_case(&engine, &golden, &FPS, &FLOWS, 1e-3);
    // A second call: same bits, and no new device buffers.
    let (pc1, pc2) = (rows3(&golden["pc1"]), rows3(&golden["pc2"]));
    let opts = FlowOptions { sampling: Sampling::AsGiven, all_levels: true };
    let a = engine.flow(&pc1, &pc2, &opts).unwrap();
    let allocs = engine.gpu().pool.stats().allocations;
    let b = engine.flow(&pc1, &pc2, &opts).unwrap();
    assert_eq!(engine.gpu().pool.stats().allocations, allocs, "second run allocated pooled buffers");
    assert_eq!(a.flow, b.flow);
    assert_eq!(a.coarse[2].flow, b.coarse[2].flow);
}

/// The authors' graph, through the same conversion as `halflow convert`.
#[test]
fn ft3d_matches_the_official_tf_graph() {
    let _s = serial();
    let engine = Engine::with_gpu(gpu(), &common::official_weights(), Preset::FT3D).unwrap();
    check_case(&engine, &common::official_case(), &common::OFFICIAL_FPS, &FLOWS, 1e-3);
}

#[test]
fn wrong_weights_are_named() {
    let mut tensors: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let w = synthetic_weights();
    for name in w.names() {
        let t = w.get(name);
        tensors.push((name.to_string(), t.shape.clone(), t.data.clone()));
    }
    // Missing tensor.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.safetensors");
    let keep: Vec<_> = tensors.iter().filter(|t| t.0 != "flow3.bias").collect();
    write_st(&path, &keep);
    let err = Weights::load(&path).unwrap_err().to_string();
    assert!(err.contains("missing tensor flow3.bias"), "{err}");
    // Wrong shape.
    let mut bad: Vec<(String, Vec<usize>, Vec<f32>)> = tensors.clone();
    let t = bad.iter_mut().find(|t| t.0 == "sa1.layer0.conv0.weight").unwrap();
    t.1 = vec![6, 8];
    t.2.truncate(48);
    write_st(&path, &bad.iter().collect::<Vec<_>>());
    let err = Weights::load(&path).unwrap_err().to_string();
    assert!(err.contains("sa1.layer0.conv0.weight") && err.contains("shape"), "{err}");
}

fn write_st(path: &std::path::Path, tensors: &[&(String, Vec<usize>, Vec<f32>)]) {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, s, d)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), bytemuck::cast_slice(d)).unwrap(),
            )
        })
        .collect();
    let meta = std::collections::HashMap::from([
        ("format_version".to_string(), "1".to_string()),
        ("network".to_string(), "halflow".to_string()),
    ]);
    safetensors::serialize_to_file(views, Some(meta), path).unwrap();
}

#[test]
fn a_dropped_graph_gives_its_buffers_back_to_the_pool() {
    let _s = serial();
    use halflow::graph::gpu::GpuGraph;
    let g = gpu();
    let build = || halflow::model::build(Preset::FT3D, synthetic_weights()).unwrap();
    let first = GpuGraph::new(&g, build()).unwrap();
    let allocs = g.pool.stats().allocations;
    assert!(allocs > 0, "the graph's slots come from the pool");
    drop(first);
    let _second = GpuGraph::new(&g, build()).unwrap();
    assert_eq!(g.pool.stats().allocations, allocs, "the second graph allocated instead of reusing the first's slots");
}

/// The kitti preset builds set conv layer 0 one cloud at a time (its
/// per-neighbour tensors would hold 2 x 33.5 MB at once); the debug graph
/// keeps the batched layer. Both must give the same bits, and the planned
/// intermediates must stay within the project's 64 MB memory target (a property of
/// the plan, the same on every device: 74.5 MB batched, 42.9 MB split).
#[test]
fn kitti_preset_layer0_one_cloud_at_a_time_gives_the_same_flow() {
    let _s = serial();
    let mut r = halflow::rng::SplitMix64::new(7);
    let mut cloud = |dx: f32| -> Vec<[f32; 3]> {
        (0..16384)
            .map(|_| {
                let (a, d) = (r.next_f64() as f32 * std::f32::consts::TAU, 2.0 + 30.0 * (r.next_f64() as f32).powi(2));
                [d * a.cos() + dx, d * a.sin(), -1.6 + 2.5 * (r.next_f64() as f32).powi(4)]
            })
            .collect()
    };
    let (pc1, pc2) = (cloud(0.0), cloud(0.4));
    let opts = FlowOptions { sampling: Sampling::AsGiven, all_levels: false };
    let split = Engine::with_gpu(gpu(), synthetic_weights(), Preset::KITTI).unwrap();
    let a = split.flow(&pc1, &pc2, &opts).unwrap();
    let split_bytes = split.executor().temp_bytes();
    drop(split);
    let batched = Engine::with_gpu_debug(gpu(), synthetic_weights(), Preset::KITTI).unwrap();
    let b = batched.flow(&pc1, &pc2, &opts).unwrap();
    assert_eq!(a.flow, b.flow, "the split layer changed the flow");
    assert!(split_bytes <= 64_000_000, "kitti intermediates {split_bytes} bytes: is layer 0 still batched?");
}
