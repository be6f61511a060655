//! The weights used when none are given: HALFlow trained on `halflow
//! simulate` data (LiDAR streets and flying objects), embedded in the
//! binary. What they were trained on and how good they are, measured with
//! this engine: `weights/README.md` (the model card).

use crate::weights::Weights;

/// Seed of the synthetic weights (`weights-format/random-weights.md`) the
/// golden files use; not the default weights.
pub const DEFAULT_WEIGHTS_SEED: u64 = 1;

/// The embedded file (project weights format, `weights-format/`).
pub const DEFAULT_WEIGHTS_FILE: &str = "weights/halflow-sim.safetensors";

static DEFAULT_WEIGHTS_BYTES: &[u8] = include_bytes!("../weights/halflow-sim.safetensors");

/// One line saying what the default weights are.
pub const DEFAULT_WEIGHTS_NOTE: &str =
    "built-in weights trained on simulated data (weights/README.md); pass --weights for others";

/// The built-in trained weights (parsed and checked on each call, ~20 ms).
pub fn default_weights() -> Weights {
    let mut w = Weights::from_bytes(DEFAULT_WEIGHTS_BYTES, DEFAULT_WEIGHTS_FILE)
        .expect("the embedded default weights are checked by the test suite");
    w.metadata.insert("note".into(), DEFAULT_WEIGHTS_NOTE.into());
    w
}

#[cfg(test)]
mod tests {
    #[test]
    fn embedded_weights_parse_and_are_trained() {
        let w = super::default_weights();
        assert_eq!(w.metadata.get("network").map(String::as_str), Some("halflow"));
        assert!(w.metadata.get("source").is_some_and(|s| s.starts_with("halflow_train")), "{:?}", w.metadata);
    }
}
