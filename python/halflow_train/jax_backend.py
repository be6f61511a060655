"""The JAX backend of halflow_ref.ops: float32, autodiff through the
features, index searches without gradient, BatchNorm with batch statistics
while training (the statistics are collected so moving averages can be
updated and re-estimated before export)."""
import jax.numpy as jnp
from jax import lax

from halflow_ref.ops import BN_EPS


def sqdist(a, b):
    d = a[:, None, :] - b[None, :, :]
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


class JaxBackend:
    """`train=True`: BatchNorm normalises with the batch's mean and (biased)
    variance over every axis but the channel one, and records them in
    `self.stats[scope] = (mean, var)`; `train=False`: moving statistics, as
    the engine runs it."""
    xp = jnp

    def __init__(self, train, layer0_neighbours=None):
        """`layer0_neighbours`: (PC1's, PC2's) layer-0 neighbour lists computed
        outside (data.layer0_neighbours, a k-d tree: the biggest search, 2048 x
        8192 points, costs ~0.1 s per cloud as a dense top-k on a CPU). They
        are used in that order for the two searches of that shape."""
        self.train = train
        self.stats = {}
        self.pending = list(layer0_neighbours or [])

    def param(self, w, name):
        return w[name]

    def knn(self, query, points, k):
        # Layer 0 searches the whole cloud (n = 4 n0) from its first n0 points;
        # PC1's encoder runs all its levels before PC2's layer 0.
        if self.pending and self.pending[0].shape == (query.shape[0], k) and points.shape[0] == 4 * query.shape[0]:
            return self.pending.pop(0)
        # Nearest first; ties in any order (training does not need the oracle's rule).
        d = sqdist(lax.stop_gradient(query), lax.stop_gradient(points))
        return lax.top_k(-d, k)[1]

    def fps(self, xyz, npoint):
        xyz = lax.stop_gradient(xyz)

        def step(i, state):
            idx, dist, last = state
            idx = idx.at[i].set(last)
            d = xyz - xyz[last]
            dist = jnp.minimum(dist, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
            return idx, dist, jnp.argmax(dist).astype(jnp.int32)

        init = (jnp.zeros(npoint, jnp.int32), jnp.full(xyz.shape[0], jnp.inf, xyz.dtype), jnp.int32(0))
        return lax.fori_loop(0, npoint, step, init)[0]

    def batch_norm(self, y, w, scope):
        g, b = w[scope + ".bn.gamma"], w[scope + ".bn.beta"]
        if self.train:
            flat = y.reshape(-1, y.shape[-1])
            mean = flat.mean(0)
            var = jnp.square(flat - mean).mean(0)
            self.stats[scope] = (lax.stop_gradient(mean), lax.stop_gradient(var))
        else:
            mean, var = w[scope + ".bn.moving_mean"], w[scope + ".bn.moving_variance"]
        return g * (y - mean) * lax.rsqrt(var + BN_EPS) + b
