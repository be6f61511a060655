//! The weights used when none are given.
//!
//! Until trained weights ship (see weights-format/README.md), the default is
//! the deterministic synthetic set of `weights-format/random-weights.md`
//! with seed 1: generated at start-up (about a second) instead of embedding
//! 19 MB of random numbers, so it works the same after `cargo install`. It
//! runs the network exactly but its flow is NOT meaningful.

use crate::weights::Weights;

/// Seed of the synthetic default weights (also the golden files' weights).
pub const DEFAULT_WEIGHTS_SEED: u64 = 1;

/// One line saying what the default weights are.
pub const DEFAULT_WEIGHTS_NOTE: &str = "untrained synthetic weights (seed 1): the flow is not meaningful; pass --weights";

pub fn default_weights() -> Weights {
    let mut w = Weights::random(DEFAULT_WEIGHTS_SEED);
    w.metadata.insert("source".into(), DEFAULT_WEIGHTS_NOTE.into());
    w
}
