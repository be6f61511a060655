"""Shared fixtures: the repository, the release CLI to compare with, engines built once per test run."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import halflow

REPO = Path(__file__).resolve().parents[3]
KITTI = REPO / "data" / "kitti-00"
# The small preset (N = 4096, n0 = 1024) keeps the many-call tests short.
SMALL = "4096"

os.environ.setdefault("HALFLOW_ADAPTER", "llvmpipe")


@pytest.fixture(scope="session")
def cli():
    """Runs `target/release/halflow ARGS`; returns the CompletedProcess (stdout/stderr text)."""
    exe = REPO / "target" / "release" / "halflow"
    if not exe.exists():
        pytest.fail(f"{exe} is missing: build it with `cargo build --release` (scripts/test.sh does)")

    def run(*args, check=True):
        p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, cwd=REPO)
        if check and p.returncode != 0:
            raise AssertionError(f"halflow {' '.join(map(str, args))} failed:\n{p.stderr}")
        return p

    return run


@pytest.fixture(scope="session")
def engine():
    return halflow.Engine()


@pytest.fixture(scope="session")
def small_engine():
    return halflow.Engine(preset=SMALL)


@pytest.fixture(scope="session")
def kitti_pair():
    """Scans 0 and 1 of the shipped KITTI sequence, (N, 3) float32, Velodyne frame."""
    return halflow.read_cloud(KITTI / "000000.bin"), halflow.read_cloud(KITTI / "000001.bin")


def velo_to_net(points):
    """KITTI Velodyne (x forward, y left, z up) to the network frame (x left, y up, z forward)."""
    return np.ascontiguousarray(points[:, [1, 2, 0]])


def same_bits(a, b):
    """Bit-identical float arrays (NaN rows included)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))


@pytest.fixture(scope="session")
def cli_kitti_flow(cli, tmp_path_factory):
    """`halflow flow 000000.bin 000001.bin --seed 0 -o x.npy` on the shipped pair: the array it wrote."""
    out = tmp_path_factory.mktemp("cli") / "x.npy"
    cli("flow", KITTI / "000000.bin", KITTI / "000001.bin", "--seed", "0", "-o", out)
    return np.load(out)
