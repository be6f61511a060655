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
