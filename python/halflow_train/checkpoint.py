"""Resumable training checkpoints and export to the project weights format.

A checkpoint is one .npz: `param/<name>`, `state/<name>` (BatchNorm moving
statistics), `opt/<i>` (optimiser leaves, in the tree order of `opt.init`),
`step`, `bn_frozen`, `rng` (numpy Generator state as JSON) and, with
`--ema`, `ema/<name>` (the moving average of the parameters). Written to a
temporary file and renamed, so an interruption never leaves a torn file.
"""
import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from halflow_ref.weights import check_weights, save_weights


def save(path, params, state, opt_state, step, rng, bn_frozen, ema=None):
    path = Path(path)
    arrays = {f"param/{k}": np.asarray(v) for k, v in params.items()}
    arrays.update({f"ema/{k}": np.asarray(v) for k, v in (ema or {}).items()})
    arrays.update({f"state/{k}": np.asarray(v) for k, v in state.items()})
    for i, leaf in enumerate(jax.tree_util.tree_leaves(opt_state)):
        arrays[f"opt/{i}"] = np.asarray(leaf)
    arrays["step"] = np.int64(step)
    arrays["bn_frozen"] = np.bool_(bn_frozen)
    arrays["rng"] = np.frombuffer(json.dumps(rng.bit_generator.state).encode(), np.uint8)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def load(path, opt):
    """(params, state, opt_state, step, rng, bn_frozen) from `path`."""
    z = np.load(path)
    params = {k[6:]: jnp.asarray(z[k]) for k in z.files if k.startswith("param/")}
    state = {k[6:]: jnp.asarray(z[k]) for k in z.files if k.startswith("state/")}
    template = opt.init(params)
    leaves, treedef = jax.tree_util.tree_flatten(template)
    saved = [k for k in z.files if k.startswith("opt/")]
    if len(saved) != len(leaves):
        raise ValueError(f"{path}: {len(saved)} optimiser tensors, this optimiser has {len(leaves)} (different settings?)")
    opt_state = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(z[f"opt/{i}"]) for i in range(len(leaves))])
    rng = np.random.default_rng()
    rng.bit_generator.state = json.loads(bytes(z["rng"]).decode())
    return params, state, opt_state, int(z["step"]), rng, bool(z["bn_frozen"])


def load_ema(path):
    """The checkpoint's moving average of the parameters, or None (saved without `--ema`)."""
    z = np.load(path)
    ema = {k[4:]: jnp.asarray(z[k]) for k in z.files if k.startswith("ema/")}
    return ema or None


def weights_from(params, state):
    return {k: np.asarray(v, np.float32) for k, v in {**params, **state}.items()}


def export(path, params, state, preset, args, step):
    """Project-format safetensors (checked against the manifest), atomically."""
    write_weights(path, weights_from(params, state), {
        "preset": preset.name,
        "source": f"halflow_train ({step} steps, seed {args.seed}){': ' + args.note if args.note else ''}",
        "training_data": ", ".join(args.data),
    })


def write_weights(path, w, meta, origin=None):
    """Checks `w` against the manifest (errors name `origin`, default `path`),
    writes it to a temporary file, renames."""
    check_weights(w, str(origin or path))
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    save_weights(tmp, w, meta)
    os.replace(tmp, path)


def export_checkpoint(ckpt, out, preset_name, note, raw=False):
    """Weights straight from a checkpoint (e.g. of an unfinished run): its
    parameters' moving average where it keeps one, unless `raw`."""
    z = np.load(ckpt)
    ema = not raw and any(k.startswith("ema/") for k in z.files)
    w = {k.split("/", 1)[1]: z[k].astype(np.float32) for k in z.files
         if k.startswith(("ema/" if ema else "param/", "state/"))}
    which = " (parameter moving average)" if ema else ""
    write_weights(out, w, {"preset": preset_name,
                           "source": f"halflow_train checkpoint step {int(z['step'])}{which}: {note}",
                           "training_data": note}, origin=ckpt)
