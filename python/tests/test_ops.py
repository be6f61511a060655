"""Each building block against an obviously-correct loop version on tiny inputs."""
import math

import numpy as np
import pytest

from halflow_ref import ops


def d2(a, b):
    return (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2])


def loop_knn(q, p, k):
    return [sorted(range(len(p)), key=lambda j: (d2(qi, p[j]), j))[:k] for qi in q]


def loop_conv(x, w, s, bn=True):
    W, b = w[s + ".weight"].astype(float), w[s + ".bias"].astype(float)
    y = [sum(x[i] * W[i, o] for i in range(len(x))) + b[o] for o in range(W.shape[1])]
    if not bn:
        return np.array(y)
    g, be, m, v = (w[s + ".bn." + n].astype(float) for n in ("gamma", "beta", "moving_mean", "moving_variance"))
    return np.array([max(0.0, g[o] * (y[o] - m[o]) / math.sqrt(v[o] + 0.001) + be[o]) for o in range(len(y))])


def loop_mlp(x, w, scopes):
    for s in scopes:
        x = loop_conv(x, w, s)
    return x


def add_layer(w, rng, scope, cin, cout, bn=True):
    w[scope + ".weight"] = rng.normal(0, 1 / math.sqrt(cin), (cin, cout)).astype(np.float32)
    w[scope + ".bias"] = rng.normal(0, 0.1, cout).astype(np.float32)
    if bn:
        w[scope + ".bn.gamma"] = rng.uniform(0.5, 1.5, cout).astype(np.float32)
        w[scope + ".bn.beta"] = rng.normal(0, 0.1, cout).astype(np.float32)
        w[scope + ".bn.moving_mean"] = rng.normal(0, 0.1, cout).astype(np.float32)
        w[scope + ".bn.moving_variance"] = rng.uniform(0.5, 1.5, cout).astype(np.float32)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def test_knn_matches_loop_with_ties(rng):
    grid = rng.integers(0, 3, (40, 3)).astype(float)  # many equal distances
    q = rng.integers(0, 3, (15, 3)).astype(float)
    for k in (1, 5, 17, 40):
        assert ops.knn(q, grid, k).tolist() == loop_knn(q, grid, k)
        assert ops.knn(q, grid, k, chunk=4).tolist() == loop_knn(q, grid, k)
    p = rng.normal(size=(50, 3))
    assert ops.knn(p, p, 7).tolist() == loop_knn(p, p, 7)
    assert (ops.knn(p, p, 1)[:, 0] == np.arange(50)).all()  # the centre itself comes first


def test_fps_matches_loop(rng):
    for xyz in (rng.normal(size=(60, 3)), rng.integers(0, 3, (60, 3)).astype(float)):
        chosen, dist = [0], [d2(x, xyz[0]) for x in xyz]
        while len(chosen) < 20:
            best = max(range(len(xyz)), key=lambda j: (dist[j], -j))  # largest, first index on ties
            chosen.append(best)
            dist = [min(dist[j], d2(xyz[j], xyz[best])) for j in range(len(xyz))]
        assert ops.fps(xyz, 20).tolist() == chosen


def test_batchnorm_inference(rng):
    w = {}
    add_layer(w, rng, "c", 3, 4)
    x = rng.normal(size=(5, 3))
    y = ops.conv(x, w, "c")
    for i in range(5):
        np.testing.assert_allclose(y[i], loop_conv(x[i], w, "c"), rtol=1e-12, atol=1e-12)
    w["c.bn.moving_variance"][:] = 0.0  # eps 0.001 keeps it finite
    assert np.isfinite(ops.conv(x, w, "c")).all()
    np.testing.assert_allclose(ops.conv(x, w, "c", bn=False), x @ w["c.weight"].astype(float) + w["c.bias"])


def test_set_conv_matches_loop(rng):
    w = {}
    for j, (a, b) in enumerate([(3 + 2, 4), (4, 4), (4, 5)]):
        add_layer(w, rng, f"sa.conv{j}", a, b)
    xyz, feat = rng.normal(size=(30, 3)), rng.normal(size=(30, 2))
    cidx = np.array([3, 0, 17, 29])
    c, f, nn = ops.set_conv(xyz, feat, cidx, 6, w, "sa")
    for i, ci in enumerate(cidx):
        nbrs = loop_knn([xyz[ci]], xyz, 6)[0]
        assert nn[i].tolist() == nbrs
        hs = [loop_mlp(np.concatenate([xyz[j] - xyz[ci], feat[j]]), w, ["sa.conv0", "sa.conv1", "sa.conv2"]) for j in nbrs]
        np.testing.assert_allclose(f[i], np.max(hs, axis=0), rtol=1e-12, atol=1e-12)


def geom(c, p):
    d = p - c
    return np.concatenate([c, p, d, [math.sqrt(float(d @ d) + 1e-20)]])


def softmax_loop(rows):  # rows: list over the attended axis of channel vectors
    rows = np.array(rows)
    out = np.empty_like(rows)
    for ch in range(rows.shape[1]):
        m = max(rows[:, ch])
        e = [math.exp(v - m) for v in rows[:, ch]]
        out[:, ch] = [v / sum(e) for v in e]
    return out


def test_cost_volume_matches_loop(rng):
    c1, c2, C = 3, 2, 4
    w = {}
    add_layer(w, rng, "cv.CV_0", 10 + c1 + c2, 5)
    add_layer(w, rng, "cv.CV_1", 5, 4)
    add_layer(w, rng, "cv.CV_2", 4, C)
    add_layer(w, rng, "cv.CV_xyz", 10, C)
    add_layer(w, rng, "cv.sum_CV_0", 2 * C, 6)
    add_layer(w, rng, "cv.sum_CV_1", 6, C)
    add_layer(w, rng, "cv.sum_xyz_encoding", 10, C)
    add_layer(w, rng, "cv.sum_cost_volume_0", C + c1 + C, 6)
    add_layer(w, rng, "cv.sum_cost_volume_1", 6, C)
    x1, f1 = rng.normal(size=(12, 3)), rng.normal(size=(12, c1))
    x2, f2 = rng.normal(size=(15, 3)), rng.normal(size=(15, c2))
    M, K = 3, 5
    out, _ = ops.cost_volume(x1, f1, x2, f2, M, K, w, "cv")

    def patch_cost(m):
        hs, As = [], []
        for k in loop_knn([x1[m]], x2, K)[0]:
            v = geom(x1[m], x2[k])
            h = loop_mlp(np.concatenate([v, f1[m], f2[k]]), w, ["cv.CV_0", "cv.CV_1", "cv.CV_2"])
            a = loop_mlp(np.concatenate([loop_conv(v, w, "cv.CV_xyz"), h]), w, ["cv.sum_CV_0", "cv.sum_CV_1"])
            hs.append(h); As.append(a)
        return (softmax_loop(As) * np.array(hs)).sum(axis=0)

    for i in range(len(x1)):
        es, bs = [], []
        for m in loop_knn([x1[i]], x1, M)[0]:
            e = patch_cost(m)
            u = geom(x1[i], x1[m])
            bs.append(loop_mlp(np.concatenate([loop_conv(u, w, "cv.sum_xyz_encoding"), f1[i], e]), w,
                               ["cv.sum_cost_volume_0", "cv.sum_cost_volume_1"]))
            es.append(e)
        np.testing.assert_allclose(out[i], (softmax_loop(bs) * np.array(es)).sum(axis=0), rtol=1e-10, atol=1e-12)


def test_set_upconv_matches_loop(rng):
    cs, cd = 3, 2
    w = {}
    add_layer(w, rng, "up.conv0", cs + 3, 4)
    add_layer(w, rng, "up.conv1", 4, 4)
    add_layer(w, rng, "up.conv2", 4, 5)
    add_layer(w, rng, "up.post-conv0", 5 + cd, 3)
    xd, fd = rng.normal(size=(20, 3)), rng.normal(size=(20, cd))
    xs, fs = rng.normal(size=(8, 3)), rng.normal(size=(8, cs))
    out, _ = ops.set_upconv(xd, fd, xs, fs, 4, w, "up")
    for i in range(20):
        hs = [loop_mlp(np.concatenate([fs[j], xs[j] - xd[i]]), w, ["up.conv0", "up.conv1", "up.conv2"])
              for j in loop_knn([xd[i]], xs, 4)[0]]
        expect = loop_conv(np.concatenate([np.max(hs, axis=0), fd[i]]), w, "up.post-conv0")
        np.testing.assert_allclose(out[i], expect, rtol=1e-12, atol=1e-12)


def test_interpolate3_matches_loop(rng):
    src, f = rng.normal(size=(10, 3)), rng.normal(size=(10, 4))
    dst = np.concatenate([rng.normal(size=(6, 3)), src[2:3]])  # last one sits on a source point
    out, _ = ops.interpolate3(dst, src, f)
    for i in range(len(dst)):
        nn = loop_knn([dst[i]], src, 3)[0]
        inv = [1.0 / max(d2(dst[i], src[j]), 1e-10) for j in nn]
        expect = sum(inv[t] / sum(inv) * f[nn[t]] for t in range(3))
        np.testing.assert_allclose(out[i], expect, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out[-1], f[2], atol=1e-8)
