"""Train HALFlow: `python -m halflow_train.train RUN_DIR --data KIND:DIR ...`.

One pair per step (the released code used batch 16 on a GPU; this is sized
for a CPU), Adam with exponentially decaying learning rate, the paper's
multi-scale loss, augmentation (data.augment). The run directory holds
`checkpoint.npz` (rewritten every --ckpt-every steps and on SIGINT/SIGTERM;
a new invocation with the same RUN_DIR resumes from it), `log.jsonl` (one
line per logged step and per validation) and, at the end or with --export,
the weights in the project format.

BatchNorm: the first steps normalise with the pair's own statistics and keep
moving averages; at `--freeze-bn-at` the statistics are re-estimated over
`--bn-pairs` training pairs and frozen, and the remaining steps train with
inference-mode BatchNorm, so the exported network is the one that was trained.
Freeze early: with one pair per step the batch statistics are that pair's,
so every BatchNorm removes the pair's mean of each channel, and with it the
global ego-motion of a LiDAR pair; the network then learns one constant flow
(seen in the first weights' run: 2,965 such steps predicted -0.71 m forward for
every pair; weights/HISTORY.md). A run started from `--init-weights` keeps the
file's statistics and trains frozen from step 0 (`--reestimate-bn` to redo them).
"""
import argparse
import json
import signal
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from halflow_ref import network
from halflow_ref.metrics import fit_errors

from . import checkpoint, data, model


def float_list(text):
    """A comma list of numbers (argparse type: a bad one is a one-line usage error)."""
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m halflow_train.train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path, help="checkpoints, log and exported weights go here (resumes if present)")
    ap.add_argument("--data", action="append", required=True, help="KIND:DIR (sim-street, sim-flying, ft3d, kitti); repeatable")
    ap.add_argument("--data-weights", type=float_list, help="comma list of draw probabilities per --data (default: equal)")
    ap.add_argument("--val", action="append", default=[], help="KIND:DIR held-out pairs for validation; repeatable")
    ap.add_argument("--val-pairs", type=int, default=16, help="pairs per validation source")
    ap.add_argument("--preset", default="ft3d", help="ft3d, kitti or N (points per cloud)")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--batch", type=int, default=1, help="pairs per step (vmapped; for a GPU)")
    ap.add_argument("--loader-threads", type=int, default=0, help="threads loading the pairs of a batch (0: none)")
    ap.add_argument("--knn-in-graph", action="store_true",
                    help="layer-0 neighbours searched by the network (top-k; fast on a GPU) instead of a k-d tree on the CPU")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--decay-steps", type=int, default=2500, help="lr *= decay-rate every this many steps (smoothly)")
    ap.add_argument("--decay-rate", type=float, default=0.5)
    ap.add_argument("--min-lr", type=float, default=1e-5, help="floor of the decayed rate (never above --lr)")
    ap.add_argument("--warmup-steps", type=int, default=0,
                    help="lr ramps linearly from 0 over this many steps (a fresh Adam on trained weights: "
                         "its first full-size steps undo part of the training)")
    ap.add_argument("--mean-weight", type=float, default=0.0,
                    help="extra weight of each level's mean error (the pair's common motion) in the loss")
    ap.add_argument("--fit-weight", type=float, default=0.0,
                    help="extra weight of each level's affine part of the error (the pair's rigid motion, turn "
                         "included: what odometry integrates) in the loss, with the --loss kind")
    ap.add_argument("--loss", choices=model.LOSSES, default="squared",
                    help="per-point loss: squared (|error|^2 / 2, the released code) or norm (|error|, the paper's eq. 12)")
    ap.add_argument("--clip", type=float, default=10.0, help="global gradient-norm clip")
    ap.add_argument("--ema", type=float, default=0.0,
                    help="keep a moving average of the parameters with this decay per step (e.g. 0.999), "
                         "validate and export it: one pair per step makes the last step's weights noisy")
    ap.add_argument("--bn-momentum", type=float, default=0.99)
    ap.add_argument("--freeze-bn-at", type=int, default=None,
                    help="step at which BatchNorm statistics are re-estimated and frozen (default: min(500, --steps); see above)")
    ap.add_argument("--bn-pairs", type=int, default=64)
    ap.add_argument("--reestimate-bn", action="store_true",
                    help="with --init-weights: re-estimate BatchNorm at --freeze-bn-at instead of keeping the file's "
                         "frozen statistics (they are what its layers were trained against)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init-weights", type=Path, default=None,
                    help="start a new run from these project-format weights (fresh optimiser) instead of Glorot initialisation")
    ap.add_argument("--ego-yaw", type=float, default=2.0, help="extra PC2 motion: yaw range, +- degrees")
    ap.add_argument("--still-p", type=float, default=0.0, help="probability of no extra PC2 motion")
    ap.add_argument("--mirror-p", type=float, default=0.0,
                    help="probability of mirroring a pair left to right (removes the streets' one-sided traffic)")
    ap.add_argument("--ego-shift", type=float_list, default="0.2,0.05,0.4",
                    help="extra PC2 motion: +- range of the shift in net x (left), y (up), z (forward), metres")
    ap.add_argument("--gap-p", type=float_list, default=None,
                    help=f"sim-seq training pairs: probabilities of the frame gaps {data.SimSequence.GAPS} "
                         f"(comma list; default {','.join(map(str, data.SimSequence.GAP_P))})")
    ap.add_argument("--ckpt-every", type=int, default=200)
    ap.add_argument("--log-every", type=int, default=20)
    ap.add_argument("--val-every", type=int, default=1000)
    ap.add_argument("--time-budget", type=float, default=None, help="minutes; checkpoint and stop when spent (resume later)")
    ap.add_argument("--export", type=Path, default=None,
                    help="weights file to write at the end (default RUN_DIR/halflow.safetensors)")
    ap.add_argument("--note", default="", help="free text stored in the exported weights' metadata")
    return ap.parse_args(argv)


def schedule(a):
    warmup = a.warmup_steps
    floor = min(a.min_lr, a.lr)  # a floor above --lr would raise a small requested rate to it

    def lr(step):
        rate = jnp.maximum(a.lr * a.decay_rate ** (step / a.decay_steps), floor)
        return rate * jnp.minimum(1.0, (step + 1) / warmup) if warmup > 0 else rate
    return lr


def make_step(preset, opt, train_bn, batch=1, mean_weight=0.0, loss="squared", fit_weight=0.0):
    """One Adam step on one pair, or (batch > 1) on the mean loss of `batch` pairs
    stacked on a leading axis (vmapped; BatchNorm batch statistics are then
    averaged over the pairs)."""
    loss_fn = model.make_loss(preset, train_bn, mean_weight, loss, fit_weight)
    if batch > 1:
        per_pair = jax.vmap(loss_fn, in_axes=(None, None, 0, 0, 0, 0))

        def loss_fn(params, state, pc1, pc2, flow, nn0):  # noqa: F811 (the batched loss)
            loss, (stats, terms, epe) = per_pair(params, state, pc1, pc2, flow, nn0)
            mean = lambda t: jax.tree_util.tree_map(lambda a: a.mean(0), t)
            return loss.mean(), (mean(stats), terms.mean(0), epe.mean())

    @jax.jit
    def step(params, state, opt_state, pc1, pc2, flow, nn0=None):
        """nn0: optional (PC1, PC2) layer-0 neighbour lists."""
        (loss, (stats, terms, epe)), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, state, pc1, pc2, flow, nn0)
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, loss, stats, terms, epe, optax.tree.norm(grads)
    return step


def draw(mix, preset, rng, augment=None):
    """One training pair; `augment`: keyword arguments of data.augment, or None for none."""
    pair = mix.draw(rng)
    if augment is not None:
        pair = data.augment(pair, rng, **augment)
    return data.sample(pair, preset.n, rng)


def draw_batch(mix, preset, rng, augment, batch, knn=True, pool=None):
    """(pc1, pc2, flow, (nn0 of PC1, nn0 of PC2)) of one pair, or stacked on a
    leading axis of `batch` pairs. `knn=False`: nn0 is None (the network searches
    layer 0 itself: fast on a GPU). With a thread pool, `batch > 1` pairs load in
    parallel, each from its own generator seeded from `rng` (reproducible)."""
    def one(r):
        pc1, pc2, flow = draw(mix, preset, r, augment)
        nn = tuple(data.layer0_neighbours(pc, preset.n0, preset.k0) for pc in (pc1, pc2)) if knn else None
        return pc1, pc2, flow, nn

    if batch == 1:
        return one(rng)
    rngs = [np.random.default_rng(s) for s in rng.integers(0, 2**63, batch)]
    pairs = list(pool.map(one, rngs)) if pool else [one(r) for r in rngs]
    pc1, pc2, flow, nn = zip(*pairs)
    nn0 = (np.stack([n[0] for n in nn]), np.stack([n[1] for n in nn])) if knn else None
    return np.stack(pc1), np.stack(pc2), np.stack(flow), nn0


def validate(params, state, predict, val_sets, preset):
    """EPE3D, Acc3D Relax, the mean-motion error (distance between the predicted
    and true mean flow of a pair: the bias odometry integrates) and the rigid
    fits' rotation and translation errors (fit_errors) at the layer-0 points,
    inference-mode BatchNorm, fixed samples (seed 0 per pair)."""
    out = {}
    for name, pairs in val_sets.items():
        epe, acc, bias, rot, shift = [], [], [], [], []
        for pc1, pc2, flow in pairs:
            pred = np.asarray(predict(params, state, pc1, pc2))
            gt = flow[: preset.n0]
            e = np.linalg.norm(pred - gt, axis=1)
            rel = e / np.maximum(np.linalg.norm(gt, axis=1), 1e-20)
            epe.append(e.mean())
            acc.append(np.mean((e < 0.1) | (rel < 0.1)))
            bias.append(np.linalg.norm(pred.mean(0) - gt.mean(0)))
            a, t = fit_errors(pc1[: preset.n0], pred, gt)
            rot.append(a)
            shift.append(t)
        out[name] = {"epe3d": float(np.mean(epe)), "acc3d_relax": float(np.mean(acc)), "mean_err": float(np.mean(bias)),
                     "fit_rot_err_deg": float(np.mean(rot)), "fit_t_err": float(np.mean(shift))}
    return out


def estimate_bn(params, state, stats_fn, mix, preset, rng, pairs, augment):
    """Moving statistics = mean over `pairs` training pairs of each pair's batch statistics."""
    acc = None
    for _ in range(pairs):
        pc1, pc2, _ = draw(mix, preset, rng, augment)
        s = jax.tree_util.tree_map(np.asarray, stats_fn(params, state, pc1, pc2))
        acc = s if acc is None else jax.tree_util.tree_map(np.add, acc, s)
    out = dict(state)
    for scope, (mean, var) in acc.items():
        out[scope + ".bn.moving_mean"] = jnp.asarray(mean / pairs)
        out[scope + ".bn.moving_variance"] = jnp.asarray(var / pairs)
    return out


def main(argv=None):
    a = parse_args(argv)
    a.run_dir.mkdir(parents=True, exist_ok=True)
    preset = network.preset(int(a.preset) if a.preset.isdigit() else a.preset)
    freeze_at = a.freeze_bn_at if a.freeze_bn_at is not None else min(500, a.steps)
    gap_p = a.gap_p
    try:
        sources = [data.open_source(s, gap_p) for s in a.data]
    except ValueError as e:
        sys.exit(f"error: {e}")
    weights = a.data_weights
    if weights is not None and len(weights) != len(sources):
        sys.exit(f"error: --data-weights has {len(weights)} values for {len(sources)} --data sources")
    mix = data.Mixture(sources, weights)
    val_sets = {}
    for spec in a.val:
        src = data.open_source(spec)
        vr = np.random.default_rng(0)
        idx = np.linspace(0, len(src) - 1, min(a.val_pairs, len(src))).astype(int)
        kind, _, path = spec.partition(":")
        val_sets[f"{kind}:{path.rstrip('/').split('/')[-1]}"] = [data.sample(src.load(int(i)), preset.n, vr) for i in idx]

    shift = a.ego_shift
    if len(shift) != 3:
        sys.exit(f"error: --ego-shift {a.ego_shift!r}: expected three comma-separated ranges")
    aug = {"ego_yaw": np.radians(a.ego_yaw), "ego_shift": tuple(shift), "still_p": a.still_p, "mirror_p": a.mirror_p}
    opt = optax.chain(optax.clip_by_global_norm(a.clip), optax.adam(schedule(a)))
    ckpt_path = a.run_dir / "checkpoint.npz"
    ema = None
    if ckpt_path.exists():
        params, state, opt_state, step, rng, bn_frozen = checkpoint.load(ckpt_path, opt)
        ema = checkpoint.load_ema(ckpt_path)
        print(f"resuming {ckpt_path} at step {step}", flush=True)
    else:
        # Exported weights carry the BatchNorm statistics their layers were trained
        # against: keep them frozen. Re-estimating them on trained layers changes
        # the network (the step-2,306 export: validation EPE3D 0.43 m -> 1.39 m).
        keep_bn = a.init_weights is not None and not a.reestimate_bn
        if a.init_weights:
            params, state = model.params_from_weights(a.init_weights)
            print(f"new run from {a.init_weights}" + (" (its BatchNorm statistics kept, frozen)" if keep_bn else ""),
                  flush=True)
        else:
            params, state = model.init_params(a.seed)
        params = {k: jnp.asarray(v) for k, v in params.items()}
        state = {k: jnp.asarray(v) for k, v in state.items()}
        opt_state, step, rng, bn_frozen = opt.init(params), 0, np.random.default_rng(a.seed), keep_bn
        (a.run_dir / "config.json").write_text(json.dumps({k: str(v) for k, v in vars(a).items()}, indent=1))

    ema = (ema or dict(params)) if a.ema > 0 else None  # a resumed run without --ema drops the average
    ema_update = jax.jit(lambda e, p: jax.tree_util.tree_map(lambda x, y: a.ema * x + (1 - a.ema) * y, e, p))
    loss_terms = dict(mean_weight=a.mean_weight, loss=a.loss, fit_weight=a.fit_weight)
    train_step = make_step(preset, opt, train_bn=True, batch=a.batch, **loss_terms)
    frozen_step = make_step(preset, opt, train_bn=False, batch=a.batch, **loss_terms)
    predict, stats_fn = model.make_predict(preset), model.make_stats_fn(preset)
    log = open(a.run_dir / "log.jsonl", "a")
    stop = {"now": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__("now", True))
    pool = ThreadPoolExecutor(a.loader_threads) if a.loader_threads > 0 else None
    t_start, deadline = time.time(), (time.time() + 60 * a.time_budget) if a.time_budget else None
    run_loss = None

    def save():
        checkpoint.save(ckpt_path, params, state, opt_state, step, rng, bn_frozen, ema)

    validated_at = {"step": None}

    def report(weights, label, **extra):
        validated_at["step"] = step
        v = validate(weights, state, predict, val_sets, preset)
        log.write(json.dumps({"step": step, "val": v, **extra, "ema": ema is not None}) + "\n"); log.flush()
        print(f"{label} validation {v}", flush=True)

    while step < a.steps and not stop["now"] and (deadline is None or time.time() < deadline):
        if step >= freeze_at and not bn_frozen:
            state = estimate_bn(params, state, stats_fn, mix, preset, rng, a.bn_pairs, aug)
            bn_frozen = True
            log.write(json.dumps({"step": step, "event": "batchnorm statistics re-estimated and frozen"}) + "\n")
        pc1, pc2, flow, nn0 = draw_batch(mix, preset, rng, aug, a.batch, not a.knn_in_graph, pool)
        if bn_frozen:
            params, opt_state, loss, _, terms, epe, gnorm = frozen_step(params, state, opt_state, pc1, pc2, flow, nn0)
        else:
            params, opt_state, loss, stats, terms, epe, gnorm = train_step(params, state, opt_state, pc1, pc2, flow, nn0)
            state = model.update_moving(state, stats, a.bn_momentum)
        if ema is not None:
            ema = ema_update(ema, params)
        step += 1
        loss = float(loss)
        run_loss = loss if run_loss is None else 0.98 * run_loss + 0.02 * loss
        if step % a.log_every == 0:
            rec = {"step": step, "loss": loss, "loss_avg": run_loss, "epe_l0": float(epe), "levels": np.asarray(terms).tolist(),
                   "grad_norm": float(gnorm), "lr": float(schedule(a)(step)), "elapsed_s": round(time.time() - t_start, 1)}
            log.write(json.dumps(rec) + "\n"); log.flush()
            print(f"step {step} loss {loss:.4f} (avg {run_loss:.4f}) epe_l0 {float(epe):.3f} |g| {float(gnorm):.2f} "
                  f"lr {rec['lr']:.2e} {rec['elapsed_s']}s", flush=True)
        if step % a.ckpt_every == 0:
            save()
        if val_sets and step % a.val_every == 0:
            report(ema or params, f"step {step}")
    save()
    if step < a.steps:
        # A spent time budget is a stopping point whose weights get exported: validate
        # them unless the last step just was (a signal stops at once, unvalidated).
        if val_sets and not stop["now"] and validated_at["step"] != step:
            report(ema or params, f"step {step} (time budget spent)", budget_end=True)
        print(f"stopped at step {step} of {a.steps}; run the same command to resume", flush=True)
        return 0
    final = ema or params  # what is exported
    if not bn_frozen:
        state = estimate_bn(final, state, stats_fn, mix, preset, rng, a.bn_pairs, aug)
        bn_frozen = True
        save()
    if val_sets:
        report(final, "final", final=True)
    out = a.export or a.run_dir / "halflow.safetensors"
    checkpoint.export(out, final, state, preset, a, step)
    print(f"wrote {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
