//! Planner invariants on the real HALFlow graph (no GPU needed).

use halflow::graph::{plan, TensorKind};
use halflow::kernels::fps::Fps;
use halflow::model::{build, build_debug};
use halflow::{Preset, Weights};

#[test]
fn planner_shares_slots_only_between_disjoint_lifetimes() {
    let w = Weights::random(1);
    for preset in [Preset::FT3D, Preset::KITTI] {
        let g = build(preset, &w).unwrap();
        let p = plan(&g);
        // Position of each tensor's first write and last read among live ops.
        let mut life = vec![(usize::MAX, 0usize); g.tensors.len()];
        for (pos, &i) in p.live_ops.iter().enumerate() {
            for (t, _) in g.ops[i].outputs() {
                life[t].0 = life[t].0.min(pos);
                life[t].1 = life[t].1.max(pos);
            }
            for (t, _) in g.ops[i].inputs() {
                life[t].1 = life[t].1.max(pos);
            }
        }
        for (_, t) in &g.outputs {
            life[*t].1 = usize::MAX;
        }
        let temps: Vec<usize> = (0..g.tensors.len()).filter(|&t| p.slot_of[t].is_some()).collect();
        for (i, &a) in temps.iter().enumerate() {
            let s = p.slot_of[a].unwrap();
            assert!(p.slot_bytes[s] >= g.tensors[a].len as u64 * 4, "slot too small for {}", g.tensors[a].name);
            for &b in &temps[i + 1..] {
                if p.slot_of[b] == Some(s) {
                    let (x, y) = (life[a], life[b]);
                    assert!(
                        x.1 < y.0 || y.1 < x.0,
                        "{} and {} share a slot while both live",
                        g.tensors[a].name,
                        g.tensors[b].name
                    );
                }
            }
        }
        assert!(
            p.temp_bytes() <= p.peak_live_bytes * 3 / 2,
            "planner far above the live floor: {} vs {}",
            p.temp_bytes(),
            p.peak_live_bytes
        );
    }
}

#[test]
fn dead_nodes_are_removed_and_debug_outputs_are_extra() {
    let w = Weights::random(1);
    let g = build(Preset::FT3D, &w).unwrap();
    let p = plan(&g);
    assert!(p.live_ops.len() < g.ops.len(), "debug-only slices should be dead in the production graph");
    // PC1's encoder layer 3 is never built: every sa1.layer3 op runs on one cloud.
    for op in &g.ops {
        let any: &dyn std::any::Any = op.as_ref();
        if let Some(Fps { xyz, batch, .. }) = any.downcast_ref::<Fps>() {
            if g.tensors[*xyz].name.contains("pc2.l2") {
                assert_eq!(*batch, 1);
            }
        }
    }
    let d = build_debug(Preset::FT3D, &w).unwrap();
    assert!(d.outputs.len() > g.outputs.len());
    assert!(d.outputs.iter().any(|(n, _)| n == "emb_l2"));
    assert!(!g.outputs.iter().any(|(n, _)| n == "emb_l2"));
    assert!(g.tensors.iter().filter(|t| matches!(t.kind, TensorKind::Input)).count() == 2);
}

#[test]
fn tensors_carry_the_shapes_of_the_network_table() {
    let w = Weights::random(1);
    let g = build_debug(Preset::FT3D, &w).unwrap();
    // By output name where the graph gives one, else by tensor name.
    let shape = |name: &str| {
        let t = g.outputs.iter().find(|(n, _)| n == name).map(|o| o.1);
        let t = t.or_else(|| g.tensors.iter().position(|t| t.name == name)).unwrap_or_else(|| panic!("no tensor {name}"));
        g.tensors[t].shape
    };
    // NETWORK.md "Whole graph": channels per level come from the weights.
    for (name, want) in [
        ("xyz", [2, 8192, 3]),
        ("centres0", [2, 2048, 3]),
        ("feat.pc1.l0", [1, 2048, 32]),
        ("feat.pc1.l1", [1, 1024, 64]),
        ("feat.pc1.l2", [1, 256, 128]),
        ("feat.pc2.l3", [1, 64, 256]),
        ("emb_l2", [1, 256, 128]),
        ("feat_l3", [1, 64, 256]),
        ("feat_l4", [1, 16, 512]),
        ("up_l3", [1, 64, 512]),
        ("cv_l3", [1, 64, 256]),
        ("fine_l1", [1, 1024, 128]),
        ("h_l0", [1, 2048, 256]),
        ("flow_l3", [1, 64, 3]),
        ("flow_l0", [1, 2048, 3]),
    ] {
        assert_eq!(shape(name), want, "{name}");
    }
    for t in &g.tensors {
        assert_eq!(t.shape.iter().product::<usize>(), t.len, "{}: shape {:?}", t.name, t.shape);
    }
}

#[test]
fn check_names_a_tensor_whose_shape_is_not_its_length() {
    let w = Weights::random(1);
    let mut g = build(Preset::FT3D, &w).unwrap();
    let t = g.tensors.iter().position(|t| t.name == "feat.pc1.l1").unwrap();
    g.tensors[t].shape = [1, 1024, 63];
    let err = g.check().unwrap_err().to_string();
    assert!(err.contains("feat.pc1.l1") && err.contains("shape"), "{err}");
}
