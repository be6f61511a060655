"""examples/python/dask_scan_flow.py on a local two-worker cluster: the serial run's bytes, and a worker killed
midway loses no finished output and leaves no partial file."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, SMALL

import halflow

distributed = pytest.importorskip("distributed")

EXAMPLES = REPO / "examples" / "python"
# The workers are new processes: they import the example module from here.
sys.path.insert(0, str(EXAMPLES))
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(EXAMPLES), os.environ.get("PYTHONPATH")]))
import dask_scan_flow as example  # noqa: E402


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Two simulated sequences of 4 scans (6 pairs)."""
    root = tmp_path_factory.mktemp("dataset")
    exe = REPO / "target" / "release" / "halflow"
    for seed in (1, 2):
        subprocess.run([str(exe), "simulate", str(root / f"seq{seed}"), "--frames", "4", "--seed", str(seed)],
                       check=True, capture_output=True)
    return root


@pytest.fixture(scope="module")
def serial(dataset, tmp_path_factory):
    """Outputs of the serial run (one engine, this process): {relative path: bytes}."""
    root = tmp_path_factory.mktemp("serial") / "data"
    shutil.copytree(dataset, root)
    outs = example.run_serial(root, halflow.Engine(preset=SMALL))
    assert len(outs) == 6
    return {str(Path(o).relative_to(root)): Path(o).read_bytes() for o in outs}


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def outputs(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.glob(f"*/{example.OUTPUT_DIR}/*.npy"))}


def leftovers(root):
    return sorted(str(p) for p in root.rglob(f"*{example.TEMP_SUFFIX}"))


def test_outputs_of_a_two_worker_cluster_equal_the_serial_run(dataset, serial, client, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    assert len(client.scheduler_info()["workers"]) == 2
    outs = example.run(client, root, preset=SMALL)
    assert outputs(root) == serial and len(outs) == 6
    flow = np.load(outs[0])
    assert flow.shape == (len(halflow.read_cloud(root / "seq1" / "velodyne" / "000000.bin")), 3)
    assert np.isfinite(flow).all(), "refined scan flow: every point"
    assert not leftovers(root)


def test_a_worker_killed_midway_loses_no_finished_output_and_leaves_no_partial_file(dataset, serial, client, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    # A temporary file as a worker killed while writing leaves it: the next try of that output removes it.
    stale = root / "seq2" / example.OUTPUT_DIR / f".000001.npy.dead{example.TEMP_SUFFIX}"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"\x93NUMPY half a file")
    finished, killed = {}, []

    def on_done(path):
        p = Path(path)
        finished.setdefault(path, (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()))
        if killed:
            return
        # Kill (SIGKILL: no cleanup) a worker that is running a task right now.
        busy = [w for w, keys in client.processing().items() if keys]
        assert busy, "no task in flight after the first output"
        pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    outs = example.run(client, root, preset=SMALL, on_done=on_done)
    assert killed, "a worker was killed"
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert outputs(root) == serial and len(outs) == 6, "every output, bit-identical to the serial run"
    assert not leftovers(root), "no temporary (partial) file left"
    for path, (ino, mtime, data) in finished.items():
        p = Path(path)
        assert (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) == (ino, mtime, data), f"{path} was lost or rewritten"
    # The cluster heals: the nanny restarted the killed worker.
    deadline = time.monotonic() + 120
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.5)
    assert len(client.scheduler_info()["workers"]) == 2


def test_the_example_runs_from_the_command_line_serially(dataset, serial, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    p = subprocess.run([sys.executable, str(EXAMPLES / "dask_scan_flow.py"), str(root), "--serial", "--preset", SMALL],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert outputs(root) == serial
    again = subprocess.run([sys.executable, str(EXAMPLES / "dask_scan_flow.py"), str(tmp_path / "empty")],
                           capture_output=True, text=True)
    assert again.returncode == 1 and again.stderr.startswith("error: ")
