"""The trainable network: parameters, the multi-scale loss, BatchNorm
statistics, all on halflow_ref.network.forward_centred (the oracle's code)."""
import jax
import jax.numpy as jnp
import numpy as np

from halflow_ref import network
from halflow_ref.weights import load_manifest

from .jax_backend import JaxBackend

# NETWORK.md, "Multi-scale training loss": flow_l0..l3 weights.
LEVEL_WEIGHTS = (0.2, 0.4, 0.8, 1.6)
STATE_SUFFIXES = (".bn.moving_mean", ".bn.moving_variance")


def is_state(name):
    return name.endswith(STATE_SUFFIXES)


def init_params(seed, manifest=None):
    """Glorot-uniform weights (the released code's xavier initialiser), zero
    biases, BatchNorm gamma 1 / beta 0, moving statistics 0 / 1. Returns
    (params, state): trainable tensors and BatchNorm moving statistics."""
    rng = np.random.default_rng(seed)
    params, state = {}, {}
    for t in manifest or load_manifest():
        name, shape = t["name"], tuple(t["shape"])
        if name.endswith(".bn.moving_mean") or name.endswith(".bn.beta") or name.endswith(".bias"):
            a = np.zeros(shape, np.float32)
        elif name.endswith(".bn.moving_variance") or name.endswith(".bn.gamma"):
            a = np.ones(shape, np.float32)
        else:
            lim = np.sqrt(6.0 / (shape[0] + shape[1]))
            a = rng.uniform(-lim, lim, shape).astype(np.float32)
        (state if is_state(name) else params)[name] = a
    return params, state


def params_from_weights(path):
    """(params, state) of a project-format weights file (checked against the manifest)."""
    from halflow_ref.weights import load_weights
    w, _ = load_weights(path)
    params = {k: np.asarray(v, np.float32) for k, v in w.items() if not is_state(k)}
    state = {k: np.asarray(v, np.float32) for k, v in w.items() if is_state(k)}
    return params, state


def run(params, state, pc1, pc2, preset, train, layer0_neighbours=None):
    """Forward pass on one pair as the engine runs it: both clouds centred by
    PC1's mean. Returns (intermediates, BatchNorm batch statistics)."""
    be = JaxBackend(train, layer0_neighbours)
    c = pc1.mean(0)
    r = network.forward_centred(pc1 - c, pc2 - c, {**params, **state}, preset, be)
    return r, be.stats


def level_targets(r, gt0):
    """Ground truth at each level: level l's points are FPS picks of level l-1's."""
    g1 = gt0[r["fps.pc1.l1"]]
    g2 = g1[r["fps.pc1.l2"]]
    g3 = g2[r["fps.l3_flow"]]
    return gt0, g1, g2, g3


# Smoothing of the paper's norm loss at zero error (m): sqrt(|d|^2 + eps^2) - eps
# has a gradient everywhere and differs from |d| by under 1 mm.
NORM_EPS = 1e-3
# The kinds of point_loss (the trainer's --loss choices).
LOSSES = ("squared", "norm")


def point_loss(d, kind):
    """Per-point loss of error vectors d [..., 3]: "squared" (the released code,
    |d|^2 / 2: its gradient vanishes as the error does, and under doubt it
    answers the mean of the possible motions, shrunk toward zero) or "norm"
    (the paper's eq. 12, |d|: the same pull on a 5 cm error as on a 1 m one,
    and the median-like answer under doubt)."""
    if kind == "squared":
        return jnp.sum(jnp.square(d), -1) / 2
    if kind == "norm":
        return jnp.sqrt(jnp.sum(jnp.square(d), -1) + NORM_EPS**2) - NORM_EPS
    raise ValueError(f"unknown loss {kind!r} ({' or '.join(LOSSES)})")


def affine_part(x, d):
    """The least-squares affine field A x + b closest to the error field d at the
    points x (both [n, 3]), evaluated at x. Fits are linear, so it is the
    affine fit of the prediction minus that of the truth: a rigid fit's error
    (the turn, whose error grows with distance, and the shift) lies in it."""
    c = x - jnp.mean(x, 0)
    c = c / (jnp.sqrt(jnp.mean(jnp.square(c))) + 1e-6)  # conditioning only
    xa = jnp.concatenate([c, jnp.ones_like(c[:, :1])], 1)
    coef = jnp.linalg.solve(xa.T @ xa + 1e-6 * jnp.eye(4), xa.T @ d)
    return xa @ coef


def multiscale_loss(r, gt0, mean_weight=0.0, kind="squared", fit_weight=0.0, xyz0=None):
    """sum_l w_l * (mean over level-l points of point_loss(pred - gt)
    + mean_weight * |mean over level-l points of (pred - gt)|^2 / 2
    + fit_weight * mean over level-l points of point_loss(affine_part(pred - gt))).

    The second term weighs the error every point shares (the pair's common
    motion, what a rigid fit and odometry integrate) `mean_weight` times more:
    per-point squared error alone let the network shrink the whole flow. The
    third (needs xyz0, the layer-0 points) does the same for the pair's whole
    rigid motion, turn included (the mean is its constant part), with the
    per-point loss's kind, so under "norm" it keeps its pull as it shrinks."""
    terms = []
    xs = level_targets(r, xyz0) if fit_weight else [None] * 4
    for l, (g, x) in enumerate(zip(level_targets(r, gt0), xs)):
        d = r[f"flow_l{l}"] - g
        t = jnp.mean(point_loss(d, kind))
        if mean_weight:
            t = t + mean_weight * jnp.sum(jnp.square(jnp.mean(d, 0))) / 2
        if fit_weight:
            t = t + fit_weight * jnp.mean(point_loss(affine_part(x, d), kind))
        terms.append(t)
    return sum(w * t for w, t in zip(LEVEL_WEIGHTS, terms)), terms


def make_loss(preset, train_bn, mean_weight=0.0, kind="squared", fit_weight=0.0):
    def loss_fn(params, state, pc1, pc2, flow, nn0=None):
        r, stats = run(params, state, pc1, pc2, preset, train_bn, nn0)
        total, terms = multiscale_loss(r, flow[: preset.n0], mean_weight, kind, fit_weight, pc1[: preset.n0])
        epe = jnp.mean(jnp.linalg.norm(r["flow_l0"] - flow[: preset.n0], axis=-1))
        return total, (stats, jnp.stack(terms), epe)
    return loss_fn


def update_moving(state, stats, momentum):
    """Exponential moving averages of the batch statistics (TF BatchNorm)."""
    out = dict(state)
    for scope, (mean, var) in stats.items():
        out[scope + ".bn.moving_mean"] = momentum * state[scope + ".bn.moving_mean"] + (1 - momentum) * mean
        out[scope + ".bn.moving_variance"] = momentum * state[scope + ".bn.moving_variance"] + (1 - momentum) * var
    return out


def make_stats_fn(preset):
    """Batch statistics of every BatchNorm on one pair (training-mode pass)."""
    @jax.jit
    def stats_fn(params, state, pc1, pc2):
        return run(params, state, pc1, pc2, preset, True)[1]
    return stats_fn


def make_predict(preset):
    """Inference pass (moving statistics): flow at the n0 layer-0 points."""
    @jax.jit
    def predict(params, state, pc1, pc2):
        return run(params, state, pc1, pc2, preset, False)[0]["flow_l0"]
    return predict
