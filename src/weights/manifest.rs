//! The weights manifest (`weights-format/manifest.json`), embedded at build
//! time: every tensor's name, shape and the TF variable it comes from.

use std::collections::HashMap;
use std::sync::OnceLock;

use serde::Deserialize;

/// One tensor of the format.
#[derive(Clone, Debug, Deserialize)]
pub struct ManifestEntry {
    /// Our name, e.g. `sa1.layer0.conv0.weight`.
    pub name: String,
    /// Our shape: `[in, out]` for weights, `[out]` otherwise.
    pub shape: Vec<usize>,
    /// The variable in the released TF checkpoint, e.g. `sa1/layer0/conv0/weights`.
    pub tf_name: String,
    /// Its TF shape: `[1, 1, in, out]` (conv2d) or `[1, in, out]` (conv1d).
    pub tf_shape: Vec<usize>,
}

/// The parsed manifest with lookups by either name.
#[derive(Debug, Deserialize)]
pub struct Manifest {
    /// The weights format's version (`weights-format/README.md`).
    pub format_version: u32,
    /// The network the tensors are for.
    pub network: String,
    /// Element type of every tensor (`F32`).
    pub dtype: String,
    /// Tensors in the format.
    pub count: usize,
    /// In file order (sorted by TF name).
    pub tensors: Vec<ManifestEntry>,
    #[serde(skip)]
    by_name: HashMap<String, usize>,
    #[serde(skip)]
    by_tf_name: HashMap<String, usize>,
}

impl Manifest {
    /// The entry with our name `name`.
    pub fn get(&self, name: &str) -> Option<&ManifestEntry> {
        self.by_name.get(name).map(|&i| &self.tensors[i])
    }
    /// The entry of TF variable `tf_name`.
    pub fn get_tf(&self, tf_name: &str) -> Option<&ManifestEntry> {
        self.by_tf_name.get(tf_name).map(|&i| &self.tensors[i])
    }
}

/// The embedded manifest (parsed once).
pub fn manifest() -> &'static Manifest {
    static MANIFEST: OnceLock<Manifest> = OnceLock::new();
    MANIFEST.get_or_init(|| {
        let text = include_str!("../../weights-format/manifest.json");
        let mut m: Manifest = serde_json::from_str(text).expect("embedded manifest.json is valid");
        assert_eq!(m.count, m.tensors.len(), "manifest count");
        for (i, t) in m.tensors.iter().enumerate() {
            m.by_name.insert(t.name.clone(), i);
            m.by_tf_name.insert(t.tf_name.clone(), i);
        }
        m
    })
}
