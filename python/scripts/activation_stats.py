"""Per-layer activation statistics of the network under synthetic weights.

Used to tune the constants of halflow_ref.random_weights (activations should
neither vanish nor explode, softmax inputs should not be all equal).
Run: python python/scripts/activation_stats.py [--seed 1] [--tfnames]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

from halflow_ref import convert_tfnames, forward, ops
from halflow_ref.random_weights import random_weights



def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tfnames", action="store_true", help="use the official fixture's synthetic weights")
    ap.add_argument("--fixtures", default="/work/shared/fixtures/official-graph-ft3d")
    a = ap.parse_args()
    fx = Path(a.fixtures)
    w = convert_tfnames(fx / "weights-tfnames.safetensors") if a.tfnames else random_weights(a.seed)
    pc1, pc2 = np.load(fx / "pc1.npy"), np.load(fx / "pc2.npy")
    rows = []
    orig = ops.conv

    def traced(x, wts, scope, bn=True):
        y = orig(x, wts, scope, bn)
        rows.append((scope, y))
        return y

    ops.conv = traced
    try:
        r = forward(pc1, pc2, w, "ft3d", intermediates=True)
    finally:
        ops.conv = orig
    seen = set()
    print(f"{'layer':42s} {'rms':>9s} {'max':>9s} {'zero%':>6s}")
    for scope, y in rows:
        if scope in seen:  # encoder layers run twice (PC1, PC2): report the first
            continue
        seen.add(scope)
        print(f"{scope:42s} {np.sqrt((y * y).mean()):9.4f} {np.abs(y).max():9.3f} {100 * (y == 0).mean():6.1f}")
    print("softmax inputs: mean over (point, channel) of std over the attended axis; share of rows with spread < 1e-6")
    for k in sorted(k for k in r if k.startswith("att.")):
        a_ = r[k]
        spread = a_.max(axis=1) - a_.min(axis=1)
        print(f"{k:42s} std {a_.std(axis=1).mean():9.4f}  flat {100 * (spread < 1e-6).mean():5.1f}%")
    for k in ("flow_l0", "flow_l1", "flow_l2", "flow_l3"):
        f = r[k]
        print(f"{k:42s} rms {np.sqrt((f * f).mean()):9.4f}  max {np.abs(f).max():8.4f}")




if __name__ == "__main__":
    sys.exit(main())
