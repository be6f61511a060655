"""Weights in the project format (weights-format/README.md) and the TF-name converter."""
import json
import os
from pathlib import Path

import numpy as np

from .safetensors_io import read_safetensors, write_safetensors

# The manifest lives once, in the repository's weights-format/ (not copied here).
DEFAULT_MANIFEST = Path(__file__).resolve().parents[2] / "weights-format" / "manifest.json"

# Linear flow heads: 1x1 conv with bias, no BatchNorm, no ReLU.
HEADS = ("fc2", "fc2_flow3", "flow1", "flow2", "flow3")


def manifest_path():
    return Path(os.environ.get("HALFLOW_MANIFEST", DEFAULT_MANIFEST))


def load_manifest(path=None):
    """The list of tensor records {name, shape, tf_name, tf_shape}."""
    with open(path or manifest_path()) as f:
        return json.load(f)["tensors"]


def check_weights(weights, path="weights", manifest=None):
    """Raises ValueError naming the first missing/extra/mis-shaped tensor."""
    manifest = manifest or load_manifest()
    for t in manifest:
        a = weights.get(t["name"])
        if a is None:
            raise ValueError(f"{path}: missing tensor {t['name']}")
        if list(a.shape) != list(t["shape"]):
            raise ValueError(f"{path}: tensor {t['name']} has shape {list(a.shape)}, expected {t['shape']}")
    extra = set(weights) - {t["name"] for t in manifest}
    if extra:
        raise ValueError(f"{path}: unexpected tensor {sorted(extra)[0]}")


def load_weights(path, manifest=None):
    """Reads a project-format safetensors file, checks it against the manifest."""
    w, meta = read_safetensors(path)
    check_weights(w, str(path), manifest)
    return w, meta


def convert_tfnames(path, manifest=None):
    """Loads a TF-named safetensors file (e.g. fixtures/official-graph-ft3d/
    weights-tfnames.safetensors) into our names and shapes via the manifest."""
    manifest = manifest or load_manifest()
    tf, _ = read_safetensors(path)
    out = {}
    for t in manifest:
        a = tf.get(t["tf_name"])
        if a is None:
            raise ValueError(f"{path}: missing TF variable {t['tf_name']}")
        if list(a.shape) != list(t["tf_shape"]):
            raise ValueError(f"{path}: {t['tf_name']} has shape {list(a.shape)}, expected {t['tf_shape']}")
        out[t["name"]] = np.ascontiguousarray(a.reshape(t["shape"]), dtype=np.float32)
    return out


def save_weights(path, weights, metadata):
    """Writes project-format weights (F32) with the required metadata keys."""
    meta = {"format_version": "1", "network": "halflow"}
    meta.update(metadata)
    write_safetensors(path, {k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}, meta)
