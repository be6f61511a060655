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

pub use convert::{convert_bundle_bytes, convert_checkpoint, convert_tf_safetensors_bytes, resolve_checkpoint, CheckpointInput};
pub use manifest::{manifest, Manifest, ManifestEntry};

/// The BatchNorm epsilon of the released model (tf_util batch_norm, 1e-3).
pub const BN_EPSILON: f64 = 0.001;

/// Value of the `format_version` metadata key this code writes and reads.
pub const FORMAT_VERSION: &str = "1";

/// Largest weights file read: the format is 19 MB of values plus a 50 KB
/// header, so anything far larger is the wrong file.
pub const MAX_WEIGHTS_BYTES: u64 = 256 << 20;

/// Largest safetensors JSON header accepted (ours is about 50 KB).
pub const MAX_HEADER_BYTES: usize = 16 << 20;

/// Refuses NaN and infinities: such weights give NaN flow that nothing
/// downstream can tell from a result. The message gives the first one.
pub(crate) fn check_finite(values: &[f32]) -> std::result::Result<(), String> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(format!("value {} at index {i} is not finite (NaN/inf weights are refused)", values[i])),
        None => Ok(()),
    }
}

/// Reads a whole file of at most [`MAX_WEIGHTS_BYTES`].
pub(crate) fn read_weights_file(path: &Path) -> Result<Vec<u8>> {
    crate::io::poses::read_capped(path, MAX_WEIGHTS_BYTES, "a weights file")
}

/// One tensor's entry in a safetensors header, as far as the guard reads it.
#[derive(serde::Deserialize)]
struct HeaderEntry {
    data_offsets: (u64, u64),
}

/// Checks what the safetensors crate takes on trust before it parses: the
/// header length (capped at [`MAX_HEADER_BYTES`], inside the file) and every
/// tensor's end offset inside the data (its own end-of-buffer sum can
/// overflow on offsets near 2^64). Then parses.
pub(crate) fn parse_safetensors_checked(bytes: &[u8]) -> std::result::Result<safetensors::SafeTensors<'_>, String> {
    let not = |why: String| format!("not a safetensors file ({why})");
    let Some(len_bytes) = bytes.get(..8) else {
        return Err(not(format!("{} bytes is shorter than the 8-byte header length", bytes.len())));
    };
    let header_len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
    let data_len = (bytes.len() as u64 - 8)
        .checked_sub(header_len)
        .ok_or_else(|| not(format!("header length {header_len} runs past the end of the {}-byte file", bytes.len())))?;
    if header_len > MAX_HEADER_BYTES as u64 {
        return Err(not(format!("header length {header_len} exceeds the limit of {MAX_HEADER_BYTES} bytes")));
    }
    let header = &bytes[8..8 + header_len as usize];
    let entries: HashMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| not(format!("bad header: {e}")))?;
    for (name, value) in entries.iter().filter(|(k, _)| k.as_str() != "__metadata__") {
        let entry: HeaderEntry = serde::Deserialize::deserialize(value).map_err(|e| not(format!("tensor {name}: {e}")))?;
        if entry.data_offsets.1 > data_len {
            return Err(not(format!("tensor {name} ends at byte {} of {data_len} data bytes", entry.data_offsets.1)));
        }
    }
    safetensors::SafeTensors::deserialize(bytes).map_err(|e| not(e.to_string()))
}

/// Parses and checks a halflow weights file held in memory (see
/// [`Weights::from_bytes`]); `name` (a file name) prefixes every error.
pub fn parse_safetensors(bytes: &[u8], name: &str) -> Result<Weights> {
    Weights::from_bytes(bytes, name)
}

/// A dense row-major f32 tensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Dimension sizes.
    pub shape: Vec<usize>,
    /// The values (the product of `shape` of them).
    pub data: Vec<f32>,
}

/// A complete, checked set of network weights.
#[derive(Clone, Debug)]
pub struct Weights {
    tensors: BTreeMap<String, Tensor>,
    /// The safetensors header's metadata (`format_version`, `network`, `source`, ...).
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
        let bytes = read_weights_file(path)?;
        Weights::from_bytes(&bytes, &path.display().to_string())
    }

    /// Parses safetensors bytes and checks the metadata (`format_version`
    /// "1", `network` "halflow"), then that every manifest tensor is present
    /// with its exact shape and dtype F32, and nothing else is; the error
    /// names the first mismatch, prefixed by `origin` (a file name). Every
    /// value must be finite (the error names the tensor).
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Weights> {
        let st = parse_safetensors_checked(bytes).map_err(|e| Error::Weights(format!("{origin}: {e}")))?;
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
        // Sorted, so the first bad tensor named is the same on every run.
        let views: BTreeMap<String, safetensors::tensor::TensorView> = st.tensors().into_iter().collect();
        check_against_manifest(origin, views.keys().map(|s| s.as_str()), |name| {
            views.get(name).map(|v| (format!("{:?}", v.dtype()), v.shape().to_vec()))
        })?;
        let mut tensors = BTreeMap::new();
        for (name, v) in &views {
            let data: Vec<f32> = v.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            check_finite(&data).map_err(|e| Error::Weights(format!("{origin}: tensor {name}: {e}")))?;
            tensors.insert(name.clone(), Tensor { shape: v.shape().to_vec(), data });
        }
        Ok(Weights { tensors, metadata })
    }

    /// Builds weights from tensors already in our names, with the same checks
    /// as [`Weights::from_bytes`] (shape, data length and finiteness included).
    pub fn from_tensors(tensors: BTreeMap<String, Tensor>, metadata: BTreeMap<String, String>, origin: &str) -> Result<Weights> {
        check_against_manifest(origin, tensors.keys().map(|s| s.as_str()), |name| {
            tensors.get(name).map(|t| ("F32".to_string(), t.shape.clone()))
        })?;
        for (name, t) in &tensors {
            let n: usize = t.shape.iter().product();
            if t.data.len() != n {
                return Err(Error::Weights(format!("{origin}: {name} has {} values for shape {:?}", t.data.len(), t.shape)));
            }
            check_finite(&t.data).map_err(|e| Error::Weights(format!("{origin}: tensor {name}: {e}")))?;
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

    /// The tensor named `name`, if there is one.
    pub fn try_get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Tensor names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(|s| s.as_str())
    }

    /// Tensors held.
    pub fn len(&self) -> usize {
        self.tensors.len()
    }

    /// Whether no tensor is held.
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
