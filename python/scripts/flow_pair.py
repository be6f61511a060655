"""One scene-flow pass of the Python reference on a KITTI pair, as `halflow flow`
prepares it (network frame, 0 < z < 35 m, ground y < -1.35 removed, seeded
sampling, synthetic weights seed 1). Used to time the reference against the
Rust engine on the same pair (scripts/compare-reference.sh).

python python/scripts/flow_pair.py data/kitti-00/000000.bin data/kitti-00/000001.bin [--iters 3]

`--backend jax`: the same network as the trainer runs it (`halflow_train`,
float32, XLA on the CPU, compiled once before the timed runs): a yardstick of
what a framework's CPU kernels do with this graph on the same machine.
"""
import argparse
import time

import numpy as np

import halflow_ref as h
from halflow_ref.lidar import lidar_region, read_velodyne, velodyne_to_net
from halflow_ref.network import preset as get_preset
from halflow_ref.random_weights import random_weights


def load_net(path):
    p = velodyne_to_net(read_velodyne(path))
    return p[lidar_region(p)]


def jax_forward(weights, preset):
    """The trainer's jitted inference pass on `weights` (float32): a function
    of the two sampled clouds returning {"flow_l0": ...} as numpy."""
    import jax.numpy as jnp
    from halflow_train import model
    from halflow_train.model import is_state
    params = {k: jnp.asarray(v, jnp.float32) for k, v in weights.items() if not is_state(k)}
    state = {k: jnp.asarray(v, jnp.float32) for k, v in weights.items() if is_state(k)}
    predict = model.make_predict(preset)

    def forward(s1, s2):
        flow = predict(params, state, jnp.asarray(s1, jnp.float32), jnp.asarray(s2, jnp.float32))
        return {"flow_l0": np.asarray(flow.block_until_ready())}
    return forward


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pc1")
    ap.add_argument("pc2")
    ap.add_argument("--preset", default="ft3d")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iters", type=int, default=1)
    ap.add_argument("--backend", choices=["reference", "jax"], default="reference")
    a = ap.parse_args()
    w = random_weights(1)
    p1, p2 = load_net(a.pc1), load_net(a.pc2)
    n = get_preset(a.preset).n
    if a.backend == "jax":
        forward = jax_forward(w, get_preset(a.preset))
        forward(*h.prepare(p1, p2, n, a.seed)[:2])  # compiles
    else:
        def forward(s1, s2):
            return h.forward(s1, s2, w, a.preset)
    times = []
    for _ in range(a.iters):
        t = time.perf_counter()
        s1, s2, _, _ = h.prepare(p1, p2, n, a.seed)
        out = forward(s1, s2)
        times.append(time.perf_counter() - t)
    print(f"{a.backend}: {len(p1)}/{len(p2)} points, per pair median {np.median(times):.3f} s "
          f"(min {min(times):.3f}, max {max(times):.3f}, {len(times)} runs); "
          f"|flow_l0| mean {np.linalg.norm(out['flow_l0'], axis=1).mean():.4f} m")


if __name__ == "__main__":
    main()
