//! Deterministic synthetic weights, bit-exact with the Python reference
//! generator: weights-format/random-weights.md specifies the steps and
//! constants, python/halflow_ref/random_weights.py is the reference.

use super::manifest::manifest;
use super::{Tensor, Weights};
use crate::rng::{fnv1a64, SplitMix64};

/// Linear flow heads: no ReLU or BN after them, so they start small.
const HEAD_SCOPES: &[&str] = &["fc2", "fc2_flow3", "flow1", "flow2", "flow3"];

/// Per leaf: (scale, head scale, offset). For `weight` the scale is a gain,
/// multiplied by sqrt(3 / in) (uniform with the variance of He init).
const INIT: &[(&str, f64, f64, f64)] = &[
    ("weight", std::f64::consts::SQRT_2, 0.1, 0.0),
    ("bias", 0.1, 0.01, 0.0),
    ("bn.gamma", 0.1, 0.1, 1.0),
    ("bn.beta", 0.1, 0.1, 0.0),
    ("bn.moving_mean", 0.1, 0.1, 0.0),
    ("bn.moving_variance", 0.5, 0.5, 1.0),
];

/// Splits `a.b.bn.gamma` into scope `a.b` and leaf `bn.gamma`.
fn split_leaf(name: &str) -> (&str, &str) {
    for (leaf, ..) in INIT {
        if let Some(scope) = name.strip_suffix(leaf).and_then(|s| s.strip_suffix('.')) {
            return (scope, leaf);
        }
    }
    panic!("manifest tensor {name} has an unknown leaf");
}

/// Uniform in (-1, 1): 24 random bits, centred in their bucket.
fn uniform(rng: &mut SplitMix64) -> f64 {
    (((rng.next_u64() >> 40) as f64) + 0.5) * (1.0 / (1u64 << 23) as f64) - 1.0
}

/// One tensor's values for `seed` (row-major over `shape`).
pub(super) fn random_tensor(seed: u64, name: &str, shape: &[usize]) -> Vec<f32> {
    let (scope, leaf) = split_leaf(name);
    let &(_, body, head, offset) = INIT.iter().find(|(l, ..)| *l == leaf).unwrap();
    let mut scale = if HEAD_SCOPES.contains(&scope) { head } else { body };
    if leaf == "weight" {
        scale *= (3.0 / shape[0] as f64).sqrt();
    }
    let mut rng = SplitMix64::new(seed ^ fnv1a64(name));
    let n: usize = shape.iter().product();
    (0..n).map(|_| (uniform(&mut rng) * scale + offset) as f32).collect()
}

impl Weights {
    /// Synthetic weights for every manifest tensor, a pure function of `seed`
    /// (tensor `name` uses SplitMix64 seeded with `seed ^ fnv1a64(name)`).
    pub fn random(seed: u64) -> Weights {
        let tensors = manifest()
            .tensors
            .iter()
            .map(|t| {
                let data = random_tensor(seed, &t.name, &t.shape);
                (t.name.clone(), Tensor { shape: t.shape.clone(), data })
            })
            .collect();
        let mut metadata = super::standard_metadata("synthetic (halflow::weights::Weights::random)");
        metadata.insert("training_data".into(), "none".into());
        metadata.insert("seed".into(), seed.to_string());
        Weights { tensors, metadata }
    }
}
