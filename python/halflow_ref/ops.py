"""Building blocks of HALFlow (NETWORK.md).

One implementation for two uses: the float64 numpy oracle (`NUMPY`, the
default) and the JAX trainer (`halflow_train.jax_backend`, autodiff). Every
block takes `be`, a backend that supplies the array module (`be.xp`), the
index searches (`be.knn`, `be.fps`: no gradient flows through indices) and
BatchNorm (`be.batch_norm`: moving statistics at inference, batch statistics
while training).

Points are (n, 3) arrays, features (n, c); every index list is int64 and local
to the array it indexes.
"""
import numpy as np

BN_EPS = 1e-3


class NumpyBackend:
    """The oracle: float64 numpy, exact kNN/FPS tie rules, inference BatchNorm."""
    xp = np

    def param(self, w, name):
        return w[name].astype(np.float64)

    def knn(self, query, points, k):
        return knn(query, points, k)

    def fps(self, xyz, npoint):
        return fps(xyz, npoint)

    def batch_norm(self, y, w, scope):
        g, b = self.param(w, scope + ".bn.gamma"), self.param(w, scope + ".bn.beta")
        m, v = self.param(w, scope + ".bn.moving_mean"), self.param(w, scope + ".bn.moving_variance")
        return g * (y - m) / np.sqrt(v + BN_EPS) + b


NUMPY = NumpyBackend()


def sqdist(a, b):
    """Exact squared distances (len(a), len(b)): dx*dx + dy*dy + dz*dz."""
    d = a[:, None, :] - b[None, :, :]
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def knn(query, points, k, chunk=256):
    """Indices (len(query), k) of the k nearest `points` per query, nearest
    first; equal distances are ordered by lower index (exact float64)."""
    query = np.asarray(query, np.float64)
    points = np.asarray(points, np.float64)
    n = len(points)
    if k > n:
        raise ValueError(f"knn: k={k} > {n} points")
    out = np.empty((len(query), k), np.int64)
    for s in range(0, len(query), chunk):
        d = sqdist(query[s:s + chunk], points)
        out[s:s + chunk] = _smallest_k_stable(d, k)
    return out


def _smallest_k_stable(d, k):
    """Per row, the k smallest entries ordered by (value, index)."""
    q, n = d.shape
    if k == n:
        return np.argsort(d, axis=1, kind="stable")
    part = np.argpartition(d, k - 1, axis=1)[:, :k]
    t = np.take_along_axis(d, part, axis=1).max(axis=1, keepdims=True)  # k-th smallest value
    lt = d < t
    eq = d == t
    room = k - lt.sum(axis=1, keepdims=True)  # how many of the ties at t fit
    keep = lt | (eq & (np.cumsum(eq, axis=1) <= room))  # ties: lowest indices first
    cols = np.nonzero(keep)[1].reshape(q, k)  # ascending index within each row
    order = np.argsort(np.take_along_axis(d, cols, axis=1), axis=1, kind="stable")
    return np.take_along_axis(cols, order, axis=1)


def fps(xyz, npoint):
    """Farthest point sampling: start at 0, then the point of largest squared
    distance to the chosen set (first index on ties)."""
    xyz = np.asarray(xyz, np.float64)
    idx = np.empty(npoint, np.int64)
    dist = np.full(len(xyz), np.inf)
    last = 0
    for i in range(npoint):
        idx[i] = last
        d = xyz - xyz[last]
        dist = np.minimum(dist, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        last = int(np.argmax(dist))
    return idx


def conv(x, w, scope, bn=True, be=NUMPY):
    """1x1 conv `x W + b` over the last axis; with bn: relu(BN(.))."""
    y = x @ be.param(w, scope + ".weight") + be.param(w, scope + ".bias")
    if not bn:
        return y
    return be.xp.maximum(be.batch_norm(y, w, scope), 0.0)


def mlp(x, w, scopes, trace=None, be=NUMPY):
    """Stack of conv+BN+ReLU layers; `trace` (dict) collects each layer's output."""
    for s in scopes:
        x = conv(x, w, s, be=be)
        if trace is not None:
            trace[s] = x
    return x


def set_conv(xyz, feat, centre_idx, k, w, scope, trace=None, be=NUMPY):
    """SA layer: centres xyz[centre_idx]; per centre its k nearest points,
    (x_k - x_c) ⊕ f_k, MLP conv0..2, max over k. Returns (centres, feat, knn)."""
    centres = xyz[centre_idx]
    nn = be.knn(centres, xyz, k)
    grouped = be.xp.concatenate([xyz[nn] - centres[:, None, :], feat[nn]], axis=-1)
    h = mlp(grouped, w, [f"{scope}.conv{j}" for j in range(3)], trace, be)
    return centres, h.max(axis=1), nn


def _pair_geometry(centre, nbr, xp=np):
    """centre ⊕ nbr ⊕ (nbr - centre) ⊕ |nbr - centre| (10 channels)."""
    c = xp.broadcast_to(centre[:, None, :], nbr.shape)
    d = nbr - c
    norm = xp.sqrt((d * d).sum(axis=-1, keepdims=True) + 1e-20)
    return xp.concatenate([c, nbr, d, norm], axis=-1)


def softmax(a, axis, xp=np):
    e = xp.exp(a - a.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def cost_volume(xyz1, f1, xyz2, f2, m, k, w, scope, n_mlp1=3, n_mlp2=2, trace=None, be=NUMPY):
    """Attentive point mixture (NETWORK.md `cost_volume`); returns (out, info)."""
    s, xp = scope, be.xp
    nnq = be.knn(xyz1, xyz2, k)  # per PC1 point: its k nearest PC2 points
    v = _pair_geometry(xyz1, xyz2[nnq], xp)  # (n1, k, 10)
    f1b = xp.broadcast_to(f1[:, None, :], (len(f1), k, f1.shape[1]))
    h = mlp(xp.concatenate([v, f1b, f2[nnq]], -1), w, [f"{s}.CV_{j}" for j in range(n_mlp1)], trace, be)
    a = conv(v, w, f"{s}.CV_xyz", be=be)
    a = mlp(xp.concatenate([a, h], -1), w, [f"{s}.sum_CV_{j}" for j in range(n_mlp2)], trace, be)
    wk = softmax(a, 1, xp)
    e = (wk * h).sum(axis=1)  # (n1, C): one patch cost per PC1 point

    nnm = be.knn(xyz1, xyz1, m)  # per PC1 point: its m nearest PC1 points (itself included)
    u = _pair_geometry(xyz1, xyz1[nnm], xp)
    em = e[nnm]
    f1m = xp.broadcast_to(f1[:, None, :], (len(f1), m, f1.shape[1]))
    b = conv(u, w, f"{s}.sum_xyz_encoding", be=be)
    b = mlp(xp.concatenate([b, f1m, em], -1), w, [f"{s}.sum_cost_volume_{j}" for j in range(n_mlp2)], trace, be)
    wm = softmax(b, 1, xp)
    out = (wm * em).sum(axis=1)
    return out, {"knn_q": nnq, "knn_m": nnm, "att1_in": a, "att2_in": b}


def set_upconv(xyz_dense, f_dense, xyz_sparse, f_sparse, k, w, scope, n_mlp=3, trace=None, be=NUMPY):
    """Set upconv: per dense point its k nearest sparse points,
    g_sparse ⊕ (x_sparse - x_dense), MLP conv0.., max over k, ⊕ f_dense, post-conv0."""
    nn = be.knn(xyz_dense, xyz_sparse, k)
    grouped = be.xp.concatenate([f_sparse[nn], xyz_sparse[nn] - xyz_dense[:, None, :]], -1)
    h = mlp(grouped, w, [f"{scope}.conv{j}" for j in range(n_mlp)], trace, be).max(axis=1)
    out = mlp(be.xp.concatenate([h, f_dense], -1), w, [f"{scope}.post-conv0"], trace, be)
    return out, nn


def interpolate3(xyz_dst, xyz_src, f_src, be=NUMPY):
    """3-NN inverse squared-distance interpolation of f_src onto xyz_dst."""
    nn = be.knn(xyz_dst, xyz_src, 3)
    d = xyz_src[nn] - xyz_dst[:, None, :]
    d = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    inv = 1.0 / be.xp.maximum(d, 1e-10)
    wt = inv / inv.sum(axis=1, keepdims=True)
    return (wt[..., None] * f_src[nn]).sum(axis=1), nn
