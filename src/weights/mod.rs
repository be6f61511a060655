//! The halflow weights format: safetensors, one f32 tensor per parameter,
//! names and shapes fixed by `weights-format/manifest.json` (embedded), with
//! metadata `format_version`, `network`, `source`.
//!
//! Names are the released TF scopes with `/` -> `.`, `weights` -> `weight`
//! (squeezed to `[in, out]`), `biases` -> `bias`; BatchNorm is stored unfolded
//! (`bn.gamma`, `bn.beta`, `bn.moving_mean`, `bn.moving_variance`, eps
//! [`BN_EPSILON`]) and folded on demand by [`Weights::folded_conv`].

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::{Error, Result};

mod convert;
mod manifest;
mod random;
mod sstable;
pub mod tf_bundle;

pub use convert::{convert_checkpoint, resolve_checkpoint, CheckpointInput};
pub use manifest::{manifest, Manifest, ManifestEntry};

/// The BatchNorm epsilon of the released model (tf_util batch_norm, 1e-3).
pub const BN_EPSILON: f64 = 0.001;

/// Value of the `format_version` metadata key this code writes and reads.
pub const FORMAT_VERSION: &str = "1";

/// A dense row-major f32 tensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A complete, checked set of network weights.
#[derive(Clone, Debug)]
pub struct Weights {
    tensors: BTreeMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
}

/// `format_version`, `network` and `source` metadata (see
/// weights-format/README.md for the other keys: `preset`, `training_data`, `seed`).
pub fn standard_metadata(source: &str) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format_version".to_string(), FORMAT_VERSION.to_string()),
        ("network".to_string(), "halflow".to_string()),
        ("source".to_string(), source.to_string()),
    ])
}

/// Checks `names` (what a file holds) against the manifest, in manifest order
/// then extras in sorted order, and reports the first mismatch.
/// `info(name)` gives a tensor's dtype and shape.
fn check_against_manifest<'a>(
    origin: &str,
    names: impl Iterator<Item = &'a str>,
    info: impl Fn(&str) -> Option<(String, Vec<usize>)>,
) -> Result<()> {
    let fail = |msg: String| Err(Error::Weights(format!("{origin}: {msg}")));
    let m = manifest();
    for t in &m.tensors {
        let Some((dtype, shape)) = info(&t.name) else {
            return fail(format!("missing tensor {}", t.name));
        };
        if dtype != m.dtype {
            return fail(format!("{} has dtype {dtype}, expected {}", t.name, m.dtype));
        }
        if shape != t.shape {
            return fail(format!("{} has shape {:?}, expected {:?}", t.name, shape, t.shape));
        }
    }
    let mut extras: Vec<&str> = names.filter(|n| m.get(n).is_none()).collect();
    extras.sort_unstable();
    if let Some(extra) = extras.first() {
        return fail(format!("unknown tensor {extra} (not in the manifest)"));
    }
    Ok(())
}

impl Weights {
    /// Reads and checks a weights file (see [`Weights::from_bytes`]).
    pub fn load(path: &Path) -> Result<Weights> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Weights::from_bytes(&bytes, &path.display().to_string())
    }

    /// Parses safetensors bytes and checks the metadata (`format_version`
    /// "1", `network` "halflow"), then that every manifest tensor is present
    /// with its exact shape and dtype F32, and nothing else is; the error
    /// names the first mismatch, prefixed by `origin` (a file name).
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Weights> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| Error::Weights(format!("{origin}: not a safetensors file ({e})")))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| Error::Weights(format!("{origin}: not a safetensors file ({e})")))?;
        let metadata: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        for (key, want) in [("format_version", FORMAT_VERSION), ("network", "halflow")] {
            match metadata.get(key) {
                Some(v) if v == want => {}
                Some(v) => return Err(Error::Weights(format!("{origin}: metadata {key} is {v:?}, expected {want:?}"))),
                None => return Err(Error::Weights(format!("{origin}: metadata has no {key} (expected {want:?})"))),
            }
        }
        let views: HashMap<String, safetensors::tensor::TensorView> = st.tensors().into_iter().collect();
        check_against_manifest(origin, views.keys().map(|s| s.as_str()), |name| {
            views.get(name).map(|v| (format!("{:?}", v.dtype()), v.shape().to_vec()))
        })?;
        let tensors = views
            .iter()
            .map(|(name, v)| {
                let data = v.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
                (name.clone(), Tensor { shape: v.shape().to_vec(), data })
            })
            .collect();
        Ok(Weights { tensors, metadata })
    }

    /// Builds weights from tensors already in our names, with the same checks
    /// as [`Weights::from_bytes`] (shape and data length included).
    pub fn from_tensors(tensors: BTreeMap<String, Tensor>, metadata: BTreeMap<String, String>, origin: &str) -> Result<Weights> {
        check_against_manifest(origin, tensors.keys().map(|s| s.as_str()), |name| {
            tensors.get(name).map(|t| ("F32".to_string(), t.shape.clone()))
        })?;
        for (name, t) in &tensors {
            let n: usize = t.shape.iter().product();
            if t.data.len() != n {
                return Err(Error::Weights(format!("{origin}: {name} has {} values for shape {:?}", t.data.len(), t.shape)));
            }
        }
        Ok(Weights { tensors, metadata })
    }

    /// Writes these tensors with `metadata` (not `self.metadata`: callers
    /// say what the file's source is) as safetensors, atomically.
    pub fn save(&self, path: &Path, metadata: &BTreeMap<String, String>) -> Result<()> {
        let bytes: Vec<(&str, Vec<u8>)> =
            self.tensors.iter().map(|(n, t)| (n.as_str(), t.data.iter().flat_map(|v| v.to_le_bytes()).collect())).collect();
        let views = bytes.iter().zip(self.tensors.values()).map(|((n, b), t)| {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, t.shape.clone(), b)
                .expect("tensor length matches its shape");
            (*n, view)
        });
        let meta: HashMap<String, String> = metadata.clone().into_iter().collect();
        let buffer = safetensors::serialize(views, Some(meta)).map_err(|e| Error::Weights(format!("{}: {e}", path.display())))?;
        crate::io::atomic_write(path, |w| w.write_all(&buffer))
    }

    /// The tensor `name`. Panics when it does not exist: every manifest name
    /// does, so a miss is a typo in the caller (see [`Weights::try_get`]).
    pub fn get(&self, name: &str) -> &Tensor {
        self.tensors.get(name).unwrap_or_else(|| panic!("weights: no tensor named {name}"))
    }

    pub fn try_get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Tensor names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(|s| s.as_str())
    }

    pub fn len(&self) -> usize {
        self.tensors.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tensors.is_empty()
    }

    /// Total number of f32 values over all tensors.
    pub fn total_values(&self) -> usize {
        self.tensors.values().map(|t| t.data.len()).sum()
    }

    /// The 1x1 conv / dense layer `scope` as `(W [in*out] row-major, b [out])`,
    /// with BatchNorm folded in when `{scope}.bn.*` exist:
    /// `s = gamma / sqrt(var + eps)`, `W' = W * s` (per output column),
    /// `b' = (b - mean) * s + beta`. A missing bias counts as zero.
    /// Folding is done in f64 and rounded once to f32.
    pub fn folded_conv(&self, scope: &str) -> (Vec<f32>, Vec<f32>) {
        let w = self.get(&format!("{scope}.weight"));
        let out = *w.shape.last().expect("weight has a shape");
        let bias: Vec<f64> = match self.try_get(&format!("{scope}.bias")) {
            Some(b) => b.data.iter().map(|&v| v as f64).collect(),
            None => vec![0.0; out],
        };
        let bn = |leaf: &str| self.try_get(&format!("{scope}.bn.{leaf}"));
        let (Some(gamma), Some(beta), Some(mean), Some(var)) =
            (bn("gamma"), bn("beta"), bn("moving_mean"), bn("moving_variance"))
        else {
            let b = bias.iter().map(|&v| v as f32).collect();
            return (w.data.clone(), b);
        };
        let s: Vec<f64> = (0..out).map(|o| gamma.data[o] as f64 / (var.data[o] as f64 + BN_EPSILON).sqrt()).collect();
        let weight = w.data.iter().enumerate().map(|(i, &v)| (v as f64 * s[i % out]) as f32).collect();
        let b = (0..out).map(|o| ((bias[o] - mean.data[o] as f64) * s[o] + beta.data[o] as f64) as f32).collect();
        (weight, b)
    }
}

#[cfg(test)]
mod tests;
