"""Scene flow for every consecutive pair of scans of every sequence in a dataset, on a Dask cluster.

    python examples/python/dask_scan_flow.py DATASET --workers 2            # a local cluster
    python examples/python/dask_scan_flow.py DATASET --scheduler tcp://host:8786

DATASET/<sequence>/velodyne/*.bin (KITTI layout, as `halflow simulate` writes it) gives, for each scan k but
the last, DATASET/<sequence>/scene_flow/<stem of k>.npy: the flow of scan k towards scan k+1, (N, 3) float32, one
row per row of scan k (NaN outside the region), as `halflow flow k.bin k+1.bin -o out.npy` computes it.

Why Dask: dask.distributed installs from PyPI as small pure-Python wheels and starts a local cluster in seconds;
the same code runs on a multi-machine cluster (dask-jobqueue, dask-kubernetes, `dask scheduler` +
`dask worker`). Ray would do as well, but its wheel is large and its runtime heavier for a job that is just
"map a function over files".

How it scales: one task per pair; each worker process owns ONE halflow.Engine (made once per worker by a worker
plugin: building it compiles the kernels and uploads the weights), with one thread per worker, since an engine
runs one pass at a time. Run one worker per GPU (HALFLOW_ADAPTER or --adapter picks the device), or on CPU-only
nodes one worker per node (lavapipe uses every core). Every output is written to a temporary file beside it and
renamed into place, so a killed worker never leaves a partial output; a rerun skips the outputs that exist and
removes temporary files a killed task left.
"""

from __future__ import annotations

import argparse
import os
import sys
import uuid
from pathlib import Path

import numpy as np

import halflow

OUTPUT_DIR = "scene_flow"
TEMP_SUFFIX = ".partial"


def find_pairs(root: Path) -> list[tuple[Path, Path, Path]]:
    """(scan k, scan k+1, output) for every consecutive pair of every sequence under root, in name order."""
    pairs = []
    for velodyne in sorted(p for p in Path(root).glob("*/velodyne") if p.is_dir()):
        scans = sorted(velodyne.glob("*.bin"))
        for a, b in zip(scans, scans[1:]):
            pairs.append((a, b, velodyne.parent / OUTPUT_DIR / f"{a.stem}.npy"))
    return pairs


def temp_files(out: Path) -> list[Path]:
    """Temporary files of `out` (left by a writer that was killed)."""
    return sorted(out.parent.glob(f".{out.name}.*{TEMP_SUFFIX}")) if out.parent.is_dir() else []


def save_atomic(out: Path, array: np.ndarray) -> None:
    """Writes `array` as .npy at `out` in one rename: readers see the old file, or the whole new one."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}{TEMP_SUFFIX}")
    try:
        with open(tmp, "wb") as f:
            np.save(f, array)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def flow_pair(engine: halflow.Engine, pc1: Path, pc2: Path, out: Path, passes: int = 1, seed: int = 0,
              overwrite: bool = False) -> str:
    """Flow of one pair to `out` (skipped when it exists, unless overwrite)."""
    for stale in temp_files(out):  # a killed earlier try of this output
        stale.unlink(missing_ok=True)
    if out.exists() and not overwrite:
        return str(out)
    flow = engine.scan_flow(halflow.read_cloud(pc1), halflow.read_cloud(pc2), passes=passes, seed=seed)
    save_atomic(out, flow)
    return str(out)


try:
    from distributed import WorkerPlugin, get_worker
except ImportError:  # the serial run needs no Dask
    WorkerPlugin = object


class EnginePlugin(WorkerPlugin):
    """Gives each worker its own engine, built once when the worker starts (and again if it is restarted)."""

    name = "halflow-engine"

    def __init__(self, weights: str | None = None, preset: str = "ft3d", adapter: str | None = None):
        self.weights, self.preset, self.adapter = weights, preset, adapter

    def setup(self, worker):
        worker.halflow_engine = halflow.Engine(self.weights, preset=self.preset, adapter=self.adapter)


def flow_task(pc1: str, pc2: str, out: str, passes: int, seed: int, overwrite: bool) -> str:
    """One pair on a worker, with the worker's engine."""
    return flow_pair(get_worker().halflow_engine, Path(pc1), Path(pc2), Path(out), passes, seed, overwrite)


def run(client, root: Path, *, weights: str | None = None, preset: str = "ft3d", adapter: str | None = None,
        passes: int = 1, seed: int = 0, overwrite: bool = False, on_done=None) -> list[str]:
    """Maps every pair of `root` over the cluster of `client`; returns the outputs (pair order).

    `on_done(path)` is called as each output is finished (progress, tests)."""
    from distributed import as_completed

    client.register_plugin(EnginePlugin(weights, preset, adapter))
    pairs = find_pairs(root)
    futures = [
        client.submit(flow_task, str(a), str(b), str(o), passes, seed, overwrite, key=f"halflow-flow-{o}", pure=False)
        for a, b, o in pairs
    ]
    for future in as_completed(futures):
        path = future.result()
        if on_done is not None:
            on_done(path)
    return [str(o) for _, _, o in pairs]


def run_serial(root: Path, engine: halflow.Engine, *, passes: int = 1, seed: int = 0, overwrite: bool = False) -> list[str]:
    """The same outputs in this process, one engine, no Dask."""
    return [flow_pair(engine, a, b, o, passes, seed, overwrite) for a, b, o in find_pairs(root)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", type=Path, help="folder of sequences, each with velodyne/*.bin")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    ap.add_argument("--workers", type=int, default=2, help="local cluster: worker processes (one engine each)")
    ap.add_argument("--weights", help="halflow .safetensors weights (default: built in)")
    ap.add_argument("--preset", default="ft3d")
    ap.add_argument("--adapter", help="adapter name substring (default: HALFLOW_ADAPTER, else the best)")
    ap.add_argument("--passes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--overwrite", action="store_true", help="recompute outputs that exist")
    ap.add_argument("--serial", action="store_true", help="no Dask: one engine in this process")
    a = ap.parse_args(argv)
    if not find_pairs(a.dataset):
        print(f"error: {a.dataset}: no <sequence>/velodyne/ folder with 2 or more .bin scans", file=sys.stderr)
        return 1
    if a.serial:
        outs = run_serial(a.dataset, halflow.Engine(a.weights, preset=a.preset, adapter=a.adapter),
                          passes=a.passes, seed=a.seed, overwrite=a.overwrite)
    else:
        from distributed import Client, LocalCluster

        cluster = None if a.scheduler else LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True)
        with Client(a.scheduler or cluster) as client:
            outs = run(client, a.dataset, weights=a.weights, preset=a.preset, adapter=a.adapter, passes=a.passes,
                       seed=a.seed, overwrite=a.overwrite, on_done=lambda p: print(f"wrote {p}", flush=True))
        if cluster is not None:
            cluster.close()
    print(f"{len(outs)} pair(s) under {a.dataset}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
