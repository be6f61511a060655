"""Deterministic synthetic weights (weights-format/random-weights.md).

Per tensor (our name and shape): rng = SplitMix64(seed ^ fnv1a64(name));
element i (row-major): u = ((next_u64() >> 40) + 0.5) * 2**-23 - 1.0,
value = float32(u * scale + offset) with (scale, offset) from the leaf name.
Run: python -m halflow_ref.random_weights --seed 1 -o weights.safetensors
"""
import argparse
import math

import numpy as np

from .rng import fnv1a64, splitmix64_stream
from .weights import HEADS, load_manifest, save_weights

GAIN = math.sqrt(2.0)  # conv layers followed by BatchNorm + ReLU (He)
GAIN_HEAD = 0.1        # Linear flow heads
BIAS_SCALE = 0.1
BIAS_SCALE_HEAD = 0.01
# leaf -> (scale, offset); BatchNorm kept near identity.
BN_PARAMS = {
    "bn.gamma": (0.1, 1.0),
    "bn.beta": (0.1, 0.0),
    "bn.moving_mean": (0.1, 0.0),
    "bn.moving_variance": (0.5, 1.0),
}


def scale_offset(name, shape):
    """(scale, offset) of one tensor, computed in float64 exactly as documented."""
    scope, _, leaf = name.rpartition(".")
    head = scope in HEADS
    if leaf == "weight":
        gain = GAIN_HEAD if head else GAIN
        return gain * math.sqrt(3.0 / shape[0]), 0.0
    if leaf == "bias":
        return (BIAS_SCALE_HEAD if head else BIAS_SCALE), 0.0
    for key, so in BN_PARAMS.items():
        if name.endswith("." + key):
            return so
    raise ValueError(f"no synthetic-weight rule for tensor {name}")


def uniform_pm1(seed, count):
    """count values in (-1, 1): ((x >> 40) + 0.5) * 2**-23 - 1, x = SplitMix64 outputs."""
    x = splitmix64_stream(seed, count) >> np.uint64(40)
    return (x.astype(np.float64) + 0.5) * (2.0 ** -23) - 1.0


def tensor(seed, name, shape):
    scale, offset = scale_offset(name, shape)
    n = int(np.prod(shape, dtype=np.int64))
    u = uniform_pm1(seed ^ fnv1a64(name), n)
    return (u * scale + offset).astype(np.float32).reshape(shape)


def random_weights(seed, manifest=None):
    """dict name -> float32 array for every manifest tensor."""
    return {t["name"]: tensor(seed, t["name"], t["shape"]) for t in (manifest or load_manifest())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--preset", default="ft3d", help="metadata only: weights run under any preset")
    a = ap.parse_args(argv)
    w = random_weights(a.seed)
    save_weights(a.output, w, {"preset": a.preset, "source": "synthetic (halflow_ref.random_weights)",
                               "training_data": "none", "seed": str(a.seed)})
    print(f"wrote {a.output}: {len(w)} tensors, {sum(v.size for v in w.values())} values")


if __name__ == "__main__":
    main()
