"""halflow_ref: float64 numpy oracle of the HALFlow network (NETWORK.md)."""
from .network import PRESETS, Preset, forward, prepare, preset, sample_indices
from .weights import check_weights, convert_tfnames, load_manifest, load_weights, save_weights
from .safetensors_io import read_safetensors, write_safetensors

__all__ = ["PRESETS", "Preset", "forward", "prepare", "preset", "sample_indices",
           "check_weights", "convert_tfnames", "load_manifest", "load_weights", "save_weights",
           "read_safetensors", "write_safetensors"]
