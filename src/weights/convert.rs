//! From the released TF checkpoint (or a safetensors file with TF names) to
//! [`Weights`]: drop optimiser state, map each variable by the manifest
//! (`tf_name` -> `name`), check its TF shape, squeeze `[1,1,in,out]` /
//! `[1,in,out]` to `[in,out]` (same row-major data, so only the shape changes).

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use super::manifest::manifest;
use super::tf_bundle::{self, is_optimizer_state};
use super::{standard_metadata, Tensor, Weights};
use crate::{Error, Result};

/// What a `convert` input path turned out to be.
#[derive(Clone, Debug, PartialEq)]
pub enum CheckpointInput {
    /// A tensor bundle: `prefix.index` plus `prefix.data-*` shards.
    Bundle {
        /// The checkpoint prefix (`model.ckpt`).
        prefix: PathBuf,
        /// Its `.index` file.
        index: PathBuf,
    },
    /// A safetensors file (TF names or already ours).
    SafeTensors(PathBuf),
}

/// Accepts a checkpoint prefix (`model.ckpt`), its `.index`, one of its
/// `.data-NNNNN-of-NNNNN` shards, or a `.safetensors` file.
pub fn resolve_checkpoint(input: &Path) -> Result<CheckpointInput> {
    let s = input.to_string_lossy();
    if s.ends_with(".safetensors") {
        return Ok(CheckpointInput::SafeTensors(input.to_path_buf()));
    }
    let prefix = if let Some(p) = s.strip_suffix(".index") {
        p.to_string()
    } else if let Some(i) = s.rfind(".data-").filter(|&i| s[i..].contains("-of-")) {
        s[..i].to_string()
    } else {
        s.to_string()
    };
    let index = PathBuf::from(format!("{prefix}.index"));
    if !index.is_file() {
        return Err(Error::file(input, format!("not a checkpoint ({} not found) nor a .safetensors file", index.display())));
    }
    Ok(CheckpointInput::Bundle { prefix: PathBuf::from(prefix), index })
}

/// Converts a checkpoint or TF-named safetensors file (see
/// [`resolve_checkpoint`]) into checked weights whose metadata `source` is
/// `"<input file name> (converted)"`.
pub fn convert_checkpoint(input: &Path) -> Result<Weights> {
    let source = input.file_name().map_or_else(|| input.display().to_string(), |n| n.to_string_lossy().into_owned());
    let metadata = standard_metadata(&format!("{source} (converted)"));
    let (tensors, origin) = match resolve_checkpoint(input)? {
        CheckpointInput::Bundle { prefix, index } => (read_bundle(&prefix, &index)?, index),
        CheckpointInput::SafeTensors(path) => (read_tf_safetensors(&path)?, path),
    };
    Weights::from_tensors(tensors, metadata, &origin.display().to_string())
}

/// Checks a TF variable list (name, TF shape) against the manifest: every
/// name is optimiser state, a manifest `tf_name`, or (for already converted
/// files) a manifest `name`. Returns the first error message.
fn check_names<'a>(names: impl Iterator<Item = &'a str>) -> std::result::Result<(), String> {
    let m = manifest();
    let mut unknown: Vec<&str> =
        names.filter(|n| !is_optimizer_state(n) && m.get_tf(n).is_none() && m.get(n).is_none()).collect();
    unknown.sort_unstable();
    match unknown.first() {
        Some(n) => Err(format!("unknown variable {n} (not optimiser state, not in the manifest)")),
        None => Ok(()),
    }
}

fn shape_error(tf_name: &str, shape: &[i64], expected: &[usize]) -> String {
    format!("variable {tf_name} has shape {shape:?}, expected {expected:?}")
}

fn read_bundle(prefix: &Path, index_path: &Path) -> Result<BTreeMap<String, Tensor>> {
    let index = tf_bundle::read_index(index_path)?;
    let mut shards: HashMap<u32, (PathBuf, std::fs::File)> = HashMap::new();
    map_bundle(&index, &index_path.display().to_string(), |entry| {
        let (path, file) = match shards.entry(entry.shard_id) {
            Entry::Occupied(open) => open.into_mut(),
            Entry::Vacant(slot) => {
                let path = tf_bundle::data_path(prefix, entry.shard_id, index.num_shards);
                let (file, _) = crate::io::limits::open_regular(&path, "tensors are read at their offsets")?;
                slot.insert((path, file))
            }
        };
        tf_bundle::read_tensor(path, file, entry)
    })
}

/// Converts a bundle held in memory: the bytes of its `.index` and of its one
/// data shard, named `{name}.index` and `{name}.data-00000-of-00001` in errors.
/// The from-bytes twin of [`convert_checkpoint`] (fuzzing, tests).
pub fn convert_bundle_bytes(index: &[u8], data: &[u8], name: &str) -> Result<Weights> {
    let index_name = format!("{name}.index");
    let data_name = format!("{name}.data-00000-of-00001");
    let index = tf_bundle::parse_index(index, &index_name)?;
    if index.num_shards != 1 {
        return Err(Error::file(&index_name, format!("{} shards, only one given", index.num_shards)));
    }
    let tensors = map_bundle(&index, &index_name, |entry| tf_bundle::parse_tensor(&data_name, data, entry))?;
    Weights::from_tensors(tensors, standard_metadata(&format!("{name} (converted)")), &index_name)
}

/// Maps every manifest tensor to its bundle entry (checking names, shapes and
/// shard ids against the index, named `index_name`) and reads it with `read`.
fn map_bundle(
    index: &tf_bundle::BundleIndex,
    index_name: &str,
    mut read: impl FnMut(&tf_bundle::BundleEntry) -> Result<Vec<f32>>,
) -> Result<BTreeMap<String, Tensor>> {
    let bad = |msg: String| Error::file(index_name, msg);
    check_names(index.entries.iter().map(|e| e.name.as_str())).map_err(bad)?;
    let by_name: HashMap<&str, &tf_bundle::BundleEntry> = index.entries.iter().map(|e| (e.name.as_str(), e)).collect();
    let mut tensors = BTreeMap::new();
    for t in &manifest().tensors {
        let entry = by_name
            .get(t.tf_name.as_str())
            .or_else(|| by_name.get(t.name.as_str()))
            .ok_or_else(|| bad(format!("missing variable {} (for {})", t.tf_name, t.name)))?;
        let tf_shape: Vec<i64> = t.tf_shape.iter().map(|&d| d as i64).collect();
        let our_shape: Vec<i64> = t.shape.iter().map(|&d| d as i64).collect();
        if entry.shape != tf_shape && entry.shape != our_shape {
            return Err(bad(shape_error(&entry.name, &entry.shape, &t.tf_shape)));
        }
        if entry.shard_id >= index.num_shards {
            return Err(bad(format!("variable {} is in shard {} of {}", entry.name, entry.shard_id, index.num_shards)));
        }
        let data = read(entry)?;
        tensors.insert(t.name.clone(), Tensor { shape: t.shape.clone(), data });
    }
    Ok(tensors)
}

fn read_tf_safetensors(path: &Path) -> Result<BTreeMap<String, Tensor>> {
    let bytes = super::read_weights_file(path)?;
    tf_safetensors_tensors(&bytes, &path.display().to_string())
}

/// Converts a TF-named (or already converted) safetensors file held in
/// memory; `name` prefixes errors. The from-bytes twin of [`convert_checkpoint`].
pub fn convert_tf_safetensors_bytes(bytes: &[u8], name: &str) -> Result<Weights> {
    let tensors = tf_safetensors_tensors(bytes, name)?;
    Weights::from_tensors(tensors, standard_metadata(&format!("{name} (converted)")), name)
}

fn tf_safetensors_tensors(bytes: &[u8], name: &str) -> Result<BTreeMap<String, Tensor>> {
    let bad = |msg: String| Error::file(name, msg);
    let st = super::parse_safetensors_checked(bytes).map_err(bad)?;
    let views: HashMap<String, safetensors::tensor::TensorView> = st.tensors().into_iter().collect();
    check_names(views.keys().map(|s| s.as_str())).map_err(bad)?;
    let mut tensors = BTreeMap::new();
    for t in &manifest().tensors {
        let (name, view) = views
            .get_key_value(&t.tf_name)
            .or_else(|| views.get_key_value(&t.name))
            .ok_or_else(|| bad(format!("missing variable {} (for {})", t.tf_name, t.name)))?;
        if view.shape() != t.tf_shape.as_slice() && view.shape() != t.shape.as_slice() {
            let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
            return Err(bad(shape_error(name, &shape, &t.tf_shape)));
        }
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(bad(format!("variable {name} has dtype {:?}, expected F32", view.dtype())));
        }
        let data: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        super::check_finite(&data).map_err(|e| bad(format!("variable {name}: {e}")))?;
        tensors.insert(t.name.clone(), Tensor { shape: t.shape.clone(), data });
    }
    Ok(tensors)
}
