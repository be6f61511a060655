"""Building blocks of HALFlow (NETWORK.md), float64 numpy.

Points are (n, 3) arrays, features (n, c); every index list is int64 and local
to the array it indexes.
"""
import numpy as np

BN_EPS = 1e-3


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


def conv(x, w, scope, bn=True):
    """1x1 conv `x W + b` over the last axis; with bn: relu(BN(.)) (inference)."""
    y = x @ w[scope + ".weight"].astype(np.float64) + w[scope + ".bias"].astype(np.float64)
    if not bn:
        return y
    g = w[scope + ".bn.gamma"].astype(np.float64)
    b = w[scope + ".bn.beta"].astype(np.float64)
    m = w[scope + ".bn.moving_mean"].astype(np.float64)
    v = w[scope + ".bn.moving_variance"].astype(np.float64)
    y = g * (y - m) / np.sqrt(v + BN_EPS) + b
    return np.maximum(y, 0.0)


def mlp(x, w, scopes, trace=None):
    """Stack of conv+BN+ReLU layers; `trace` (dict) collects each layer's output."""
    for s in scopes:
        x = conv(x, w, s)
        if trace is not None:
            trace[s] = x
    return x


def set_conv(xyz, feat, centre_idx, k, w, scope, trace=None):
    """SA layer: centres xyz[centre_idx]; per centre its k nearest points,
    (x_k - x_c) ⊕ f_k, MLP conv0..2, max over k. Returns (centres, feat, knn)."""
    centres = xyz[centre_idx]
    nn = knn(centres, xyz, k)
    grouped = np.concatenate([xyz[nn] - centres[:, None, :], feat[nn]], axis=-1)
    h = mlp(grouped, w, [f"{scope}.conv{j}" for j in range(3)], trace)
    return centres, h.max(axis=1), nn


def _pair_geometry(centre, nbr):
    """centre ⊕ nbr ⊕ (nbr - centre) ⊕ |nbr - centre| (10 channels)."""
    c = np.broadcast_to(centre[:, None, :], nbr.shape)
    d = nbr - c
    norm = np.sqrt((d * d).sum(axis=-1, keepdims=True) + 1e-20)
    return np.concatenate([c, nbr, d, norm], axis=-1)


def softmax(a, axis):
    e = np.exp(a - a.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def cost_volume(xyz1, f1, xyz2, f2, m, k, w, scope, n_mlp1=3, n_mlp2=2, trace=None):
    """Attentive point mixture (NETWORK.md `cost_volume`); returns (out, info)."""
    s = scope
    nnq = knn(xyz1, xyz2, k)  # per PC1 point: its k nearest PC2 points
    v = _pair_geometry(xyz1, xyz2[nnq])  # (n1, k, 10)
    f1b = np.broadcast_to(f1[:, None, :], (len(f1), k, f1.shape[1]))
    h = mlp(np.concatenate([v, f1b, f2[nnq]], -1), w, [f"{s}.CV_{j}" for j in range(n_mlp1)], trace)
    a = conv(v, w, f"{s}.CV_xyz")
    a = mlp(np.concatenate([a, h], -1), w, [f"{s}.sum_CV_{j}" for j in range(n_mlp2)], trace)
    wk = softmax(a, axis=1)
    e = (wk * h).sum(axis=1)  # (n1, C): one patch cost per PC1 point

    nnm = knn(xyz1, xyz1, m)  # per PC1 point: its m nearest PC1 points (itself included)
    u = _pair_geometry(xyz1, xyz1[nnm])
    em = e[nnm]
    f1m = np.broadcast_to(f1[:, None, :], (len(f1), m, f1.shape[1]))
    b = conv(u, w, f"{s}.sum_xyz_encoding")
    b = mlp(np.concatenate([b, f1m, em], -1), w, [f"{s}.sum_cost_volume_{j}" for j in range(n_mlp2)], trace)
    wm = softmax(b, axis=1)
    out = (wm * em).sum(axis=1)
    return out, {"knn_q": nnq, "knn_m": nnm, "att1_in": a, "att2_in": b}


def set_upconv(xyz_dense, f_dense, xyz_sparse, f_sparse, k, w, scope, n_mlp=3, trace=None):
    """Set upconv: per dense point its k nearest sparse points,
    g_sparse ⊕ (x_sparse - x_dense), MLP conv0.., max over k, ⊕ f_dense, post-conv0."""
    nn = knn(xyz_dense, xyz_sparse, k)
    grouped = np.concatenate([f_sparse[nn], xyz_sparse[nn] - xyz_dense[:, None, :]], -1)
    h = mlp(grouped, w, [f"{scope}.conv{j}" for j in range(n_mlp)], trace).max(axis=1)
    out = mlp(np.concatenate([h, f_dense], -1), w, [f"{scope}.post-conv0"], trace)
    return out, nn


def interpolate3(xyz_dst, xyz_src, f_src):
    """3-NN inverse squared-distance interpolation of f_src onto xyz_dst."""
    nn = knn(xyz_dst, xyz_src, 3)
    d = xyz_src[nn] - xyz_dst[:, None, :]
    d = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    inv = 1.0 / np.maximum(d, 1e-10)
    wt = inv / inv.sum(axis=1, keepdims=True)
    return (wt[..., None] * f_src[nn]).sum(axis=1), nn
