//! Unit tests: BN folding against a hand-computed case, `random`
//! determinism and value ranges, save/load round trip.

use super::*;

fn scope_weights(with_bn: bool, with_bias: bool) -> Weights {
    let mut t = BTreeMap::new();
    let mut put = |n: &str, shape: Vec<usize>, data: Vec<f32>| {
        t.insert(format!("s.{n}"), Tensor { shape, data });
    };
    // W is [in=2, out=2] row-major: W[0] = [1, 2], W[1] = [3, 4].
    put("weight", vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]);
    if with_bias {
        put("bias", vec![2], vec![0.5, -1.0]);
    }
    if with_bn {
        put("bn.gamma", vec![2], vec![2.0, 0.5]);
        put("bn.beta", vec![2], vec![0.25, 1.0]);
        put("bn.moving_mean", vec![2], vec![1.5, -3.0]);
        put("bn.moving_variance", vec![2], vec![3.999, 0.249]);
    }
    Weights { tensors: t, metadata: BTreeMap::new() }
}

#[test]
fn folding_matches_hand_computation() {
    // var + eps = [4, 0.25]; with gamma [4, 0.25], s = [4/2, 0.25/0.5] = [2, 0.5].
    let mut w = scope_weights(true, true);
    w.tensors.get_mut("s.bn.gamma").unwrap().data = vec![4.0, 0.25];
    let (wf, bf) = w.folded_conv("s");
    assert_eq!(wf, vec![2.0, 1.0, 6.0, 2.0]);
    // b' = (b - mean) * s + beta = [(0.5-1.5)*2+0.25, (-1+3)*0.5+1] = [-1.75, 2.0]
    assert_eq!(bf, vec![-1.75, 2.0]);
}

#[test]
fn folding_without_bias_or_bn() {
    let w = scope_weights(true, false);
    let (wf, bf) = w.folded_conv("s");
    // s = [2/2, 0.5/0.5] = [1, 1]; b' = (0 - mean) * 1 + beta = [-1.25, 4.0]
    assert_eq!(wf, vec![1.0, 2.0, 3.0, 4.0]);
    assert_eq!(bf, vec![-1.25, 4.0]);
    let plain = scope_weights(false, true);
    assert_eq!(plain.folded_conv("s"), (vec![1.0, 2.0, 3.0, 4.0], vec![0.5, -1.0]));
    let bare = scope_weights(false, false);
    assert_eq!(bare.folded_conv("s").1, vec![0.0, 0.0]);
}

#[test]
fn random_is_deterministic_and_in_range() {
    let a = Weights::random(7);
    let b = Weights::random(7);
    let c = Weights::random(8);
    assert_eq!(a.len(), manifest().count);
    assert_eq!(a.total_values(), 4_740_559 + 29_824);
    let mut differs = false;
    for name in a.names() {
        assert_eq!(a.get(name), b.get(name), "{name}");
        differs |= a.get(name) != c.get(name);
        let t = a.get(name);
        let scope = name.rsplit_once('.').unwrap().0;
        let head = ["fc2", "fc2_flow3", "flow1", "flow2", "flow3"].contains(&scope);
        let (lo, hi) = match name {
            n if n.ends_with(".bn.moving_variance") => (0.5, 1.5),
            n if n.ends_with(".bn.gamma") => (0.9, 1.1),
            n if n.ends_with(".weight") => {
                let gain = if head { 0.1 } else { 2f64.sqrt() };
                let s = gain * (3.0 / t.shape[0] as f64).sqrt();
                (-s, s)
            }
            _ if head => (-0.01, 0.01), // head biases
            _ => (-0.1, 0.1),
        };
        let (min, max) = t.data.iter().fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v as f64), h.max(v as f64)));
        assert!(min >= lo && max <= hi, "{name}: [{min}, {max}] not in [{lo}, {hi}]");
        if t.data.len() >= 64 {
            // Uniform over the whole interval, not a constant or a corner of it.
            assert!(max - min > 0.8 * (hi - lo), "{name}: range [{min}, {max}]");
        }
    }
    assert!(differs, "another seed gives other weights");
}

#[test]
fn random_first_values_follow_the_spec() {
    // Recomputes the spec step by step for one tensor, independently of random.rs's table.
    let name = "fc1.bias";
    let mut rng = crate::rng::SplitMix64::new(3 ^ crate::rng::fnv1a64(name));
    let u = (((rng.next_u64() >> 40) as f64) + 0.5) * 2f64.powi(-23) - 1.0;
    assert_eq!(Weights::random(3).get(name).data[0], (u * 0.1) as f32);
    let name = "fc2.weight"; // head: gain 0.1, in = 128
    let mut rng = crate::rng::SplitMix64::new(3 ^ crate::rng::fnv1a64(name));
    let u = (((rng.next_u64() >> 40) as f64) + 0.5) * 2f64.powi(-23) - 1.0;
    assert_eq!(Weights::random(3).get(name).data[0], (u * (0.1 * (3.0f64 / 128.0).sqrt())) as f32);
}

#[test]
fn random_matches_pinned_reference_bits() {
    // Pinned in weights-format/random-weights.md (seed 1), from the Python reference.
    let w = Weights::random(1);
    let bits = |name: &str, n: usize| -> Vec<u32> { w.get(name).data[..n].iter().map(|v| v.to_bits()).collect() };
    assert_eq!(bits("sa1.layer0.conv0.weight", 4), [0x3f4163f9, 0x3f78493d, 0x3e1405a4, 0xbe01334c]);
    assert_eq!(bits("fc1.bn.moving_variance", 3), [0x3f2c9df4, 0x3f31b718, 0x3f9e55c7]);
}

#[test]
fn save_load_round_trip() {
    let w = Weights::random(1);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.safetensors");
    w.save(&path, &standard_metadata("test")).unwrap();
    let r = Weights::load(&path).unwrap();
    assert_eq!(r.metadata.get("source").map(|s| s.as_str()), Some("test"));
    assert_eq!(r.metadata.get("format_version").map(|s| s.as_str()), Some(FORMAT_VERSION));
    let mut meta = standard_metadata("test");
    meta.insert("network".into(), "pointnet".into());
    w.save(&path, &meta).unwrap();
    let e = Weights::load(&path).unwrap_err().to_string();
    assert!(e.ends_with(r#"metadata network is "pointnet", expected "halflow""#), "{e}");
    meta.remove("network");
    w.save(&path, &meta).unwrap();
    let e = Weights::load(&path).unwrap_err().to_string();
    assert!(e.ends_with("metadata has no network (expected \"halflow\")"), "{e}");
    for name in w.names() {
        assert_eq!(w.get(name), r.get(name));
    }
}
