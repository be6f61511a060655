"""The whole HALFlow graph (NETWORK.md, "Whole graph"), float64 numpy."""
from dataclasses import dataclass

import numpy as np

from . import ops
from .rng import SplitMix64


@dataclass(frozen=True)
class Preset:
    name: str
    n: int   # input points per cloud
    n0: int  # layer-0 centres (output points) = n / 4
    k0: int  # layer-0 kNN
    k1: int  # layer-1 kNN


PRESETS = {
    "ft3d": Preset("ft3d", 8192, 2048, 32, 24),
    "kitti": Preset("kitti", 16384, 4096, 64, 64),
}


def preset(name_or_n):
    """`ft3d`, `kitti`, or an int N: custom preset n0 = N/4 (>= 1024), K0=32, K1=24."""
    if isinstance(name_or_n, Preset):
        return name_or_n
    if isinstance(name_or_n, str) and name_or_n in PRESETS:
        return PRESETS[name_or_n]
    n = int(name_or_n)
    if n % 4 or n // 4 < 1024:
        raise ValueError(f"custom preset needs N divisible by 4 with N/4 >= 1024, got {n}")
    return Preset(f"custom{n}", n, n // 4, 32, 24)


def sample_indices(m, n, rng):
    """n indices into a cloud of m points, SplitMix64 partial Fisher-Yates.

    pool = [0..m) when m >= n, else [0..m) followed by n-m repeats
    rng.below(m) each (all points once, then random repeats). Then for
    i in 0..n-1: j = i + rng.below(len(pool) - i); swap pool[i], pool[j].
    The first n entries of pool are the sample, in random order.
    """
    if m <= 0:
        raise ValueError("cannot sample from an empty cloud")
    pool = list(range(m))
    if m < n:
        pool += [rng.below(m) for _ in range(n - m)]
    for i in range(n):
        j = i + rng.below(len(pool) - i)
        pool[i], pool[j] = pool[j], pool[i]
    return np.array(pool[:n], np.int64)


def prepare(pc1, pc2, n, seed):
    """Samples both clouds to n points (one SplitMix64(seed) stream: PC1's draws
    first, then PC2's), returns (pc1_sampled, pc2_sampled, idx1, idx2) before
    centring (forward() centres by PC1's mean)."""
    rng = SplitMix64(seed)
    i1 = sample_indices(len(pc1), n, rng)
    i2 = sample_indices(len(pc2), n, rng)
    return np.asarray(pc1)[i1], np.asarray(pc2)[i2], i1, i2


def center_clouds(pc1, pc2):
    """Centring as the released graph does it, in float32: the inputs are
    rounded to float32 (the graph's placeholders), centre = sequential float32
    sum of PC1's points / float32(N), both clouds minus centre in float32.
    Doing this in float64 instead moves the centre by ~1e-6 m, which flips a
    near-tie in one FPS of the official fixture (see python/README.md)."""
    p1 = np.asarray(pc1, np.float32)[:, :3]
    p2 = np.asarray(pc2, np.float32)[:, :3]
    center = np.cumsum(p1, axis=0, dtype=np.float32)[-1] / np.float32(len(p1))
    return (p1 - center).astype(np.float64), (p2 - center).astype(np.float64), center


def forward(pc1, pc2, weights, preset_name="ft3d", intermediates=False):
    """Runs the network on two clouds "as given": each already has N points in
    the network frame; the first n0 points of each are its layer-0 centres.
    Both are centred by PC1's mean (center_clouds: float32, like the graph),
    everything after that is float64; point features are zeros.

    Returns dict with flow_l0..flow_l3 (float64) and, if `intermediates`,
    FPS/kNN index lists and features (names in python/README.md).
    """
    p = preset(preset_name)
    if len(pc1) != p.n or len(pc2) != p.n:
        raise ValueError(f"preset {p.name} needs {p.n} points per cloud, got {len(pc1)} and {len(pc2)}")
    x1, x2, center = center_clouds(pc1, pc2)
    r = forward_centred(x1, x2, weights, p)
    r.update(center=center, pc1=np.asarray(pc1, np.float32)[:, :3], pc2=np.asarray(pc2, np.float32)[:, :3])
    if intermediates:
        return r
    return {k: r[k] for k in ("flow_l0", "flow_l1", "flow_l2", "flow_l3")}


def forward_centred(x1, x2, w, p, be=ops.NUMPY):
    """The graph after centring, on backend `be` (ops.NUMPY: the float64
    oracle; the trainer passes its JAX backend). Returns every intermediate."""
    xp = be.xp
    r = {}
    zeros = xp.zeros((p.n, 3), x1.dtype)
    l0 = xp.arange(p.n0)

    # Encoder (weights shared by both clouds).
    def encoder(xyz, tag, levels):
        c0, f0, nn0 = ops.set_conv(xyz, zeros, l0, p.k0, w, "sa1.layer0", be=be)
        xs, fs, nns, fp = [c0], [f0], [nn0], []
        for lvl, (npt, k) in enumerate([(1024, p.k1), (256, 16), (64, 16)][:levels], start=1):
            idx = be.fps(xs[-1], npt)
            c, f, nn = ops.set_conv(xs[-1], fs[-1], idx, k, w, f"sa1.layer{lvl}", be=be)
            xs.append(c); fs.append(f); nns.append(nn); fp.append(idx)
        for lvl in range(len(xs)):
            r[f"feat.{tag}.l{lvl}"] = fs[lvl]
            r[f"xyz.{tag}.l{lvl}"] = xs[lvl]
            r[f"knn.{tag}.l{lvl}"] = nns[lvl]
        for lvl, idx in enumerate(fp, start=1):
            r[f"fps.{tag}.l{lvl}"] = idx
        return xs, fs

    (x1_0, x1_1, x1_2), (f1_0, f1_1, f1_2) = encoder(x1, "pc1", 2)  # PC1 layer3 is unused
    (_, x2_1, x2_2, x2_3), (_, f2_1, f2_2, f2_3) = encoder(x2, "pc2", 3)

    emb, info = ops.cost_volume(x1_2, f1_2, x2_2, f2_2, 4, 32, w, "flow_embedding_2", be=be)
    r["emb_l2"] = emb
    _store_cv(r, "flow_embedding_2", info)

    idx3 = be.fps(x1_2, 64)
    x1_3, feat3, nn = ops.set_conv(x1_2, emb, idx3, 16, w, "layer3_flow", be=be)
    r["fps.l3_flow"], r["knn.l3_flow"], r["feat_l3"], r["xyz.pc1.l3"] = idx3, nn, feat3, x1_3
    idx4 = be.fps(x1_3, 16)
    x1_4, feat4, nn = ops.set_conv(x1_3, feat3, idx4, 8, w, "layer4", be=be)
    r["fps.l4"], r["knn.l4"], r["feat_l4"], r["xyz.pc1.l4"] = idx4, nn, feat4, x1_4

    up3, r["knn.up_l3"] = ops.set_upconv(x1_3, feat3, x1_4, feat4, 8, w, "up_sa_layer1", be=be)
    coarse3 = ops.conv(up3, w, "fc2_flow3", bn=False, be=be)
    cv3, info = ops.cost_volume(x1_3 + coarse3, feat3, x2_3, f2_3, 4, 6, w, "l3_cost_volume", be=be)
    _store_cv(r, "l3_cost_volume", info)
    fine3 = ops.mlp(xp.concatenate([coarse3, feat3, cv3, up3], -1), w,
                    [f"l3_finer.conv_predictor{j}" for j in range(3)], be=be)
    flow3 = ops.conv(fine3, w, "flow3", bn=False, be=be)
    r.update(up_l3=up3, coarse_l3=coarse3, cv_l3=cv3, fine_l3=fine3, flow_l3=flow3)

    up2, r["knn.up_l2"] = ops.set_upconv(x1_2, f1_2, x1_3, fine3, 8, w, "up_sa_layer2", be=be)
    coarse2, _ = ops.interpolate3(x1_2, x1_3, flow3, be)
    cv2, info = ops.cost_volume(x1_2 + coarse2, f1_2, x2_2, f2_2, 4, 6, w, "l2_cost_volume", be=be)
    _store_cv(r, "l2_cost_volume", info)
    fine2 = ops.mlp(xp.concatenate([coarse2, f1_2, cv2, up2], -1), w,
                    [f"l2_finer.conv_predictor{j}" for j in range(3)], be=be)
    flow2 = ops.conv(fine2, w, "flow2", bn=False, be=be)
    r.update(up_l2=up2, coarse_l2=coarse2, cv_l2=cv2, fine_l2=fine2, flow_l2=flow2)

    up1, r["knn.up_l1"] = ops.set_upconv(x1_1, f1_1, x1_2, fine2, 8, w, "up_sa_layer1_folw", be=be)
    coarse1, _ = ops.interpolate3(x1_1, x1_2, flow2, be)
    cv1, info = ops.cost_volume(x1_1 + coarse1, f1_1, x2_1, f2_1, 4, 6, w, "l1_cost_volume", be=be)
    _store_cv(r, "l1_cost_volume", info)
    fine1 = ops.mlp(xp.concatenate([coarse1, f1_1, cv1, up1], -1), w,
                    [f"l1_finer.conv_predictor{j}" for j in range(3)], be=be)
    flow1 = ops.conv(fine1, w, "flow1", bn=False, be=be)
    r.update(up_l1=up1, coarse_l1=coarse1, cv_l1=cv1, fine_l1=fine1, flow_l1=flow1)

    interp, _ = ops.interpolate3(x1_0, x1_1, fine1, be)
    h0 = ops.mlp(xp.concatenate([interp, f1_0], -1), w, ["fa_layer4.conv_0", "fa_layer4.conv_1"], be=be)
    h0 = ops.conv(h0, w, "fc1", be=be)
    flow0 = ops.conv(h0, w, "fc2", bn=False, be=be)
    r.update(h_l0=h0, flow_l0=flow0)
    return r


def _store_cv(r, scope, info):
    r[f"knn.{scope}.q"] = info["knn_q"]
    r[f"knn.{scope}.m"] = info["knn_m"]
    r[f"att.{scope}.k"] = info["att1_in"]
    r[f"att.{scope}.m"] = info["att2_in"]
