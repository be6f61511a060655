"""An engine reused over many calls keeps its memory flat; two threads share one engine; the GIL is released."""

import os
import threading
import time

import numpy as np
from conftest import same_bits

import halflow

# HALFLOW_PY_MEMORY_CALLS shortens it for a quick local run; the suite uses 200.
CALLS = int(os.environ.get("HALFLOW_PY_MEMORY_CALLS", "200"))
# Growth allowed between call 20 and call 200, in KiB. A leak of one call's
# input copy (60k float64 rows converted: 720 KiB) or of one dense output
# (720 KiB) would grow RSS by well over 100 MiB over 180 calls.
RSS_TOLERANCE_KIB = 16 * 1024


def rss_kib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS in /proc/self/status")


def cloud(seed, n=60_000):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-20, 20, (n, 3))
    p[:, 2] = np.abs(p[:, 2]) + 1  # in front of the sensor
    return p


def test_memory_stays_flat_over_200_calls(small_engine):
    pc1 = cloud(0)  # float64: each call converts (copies) it
    pc2 = pc1 + [0.1, 0.0, -0.2]
    base = None
    for i in range(CALLS):
        if i % 2:
            out = small_engine.scan_flow(pc1, pc2, frame="net", region=halflow.Region.all(), seed=i)
            assert out.shape == (len(pc1), 3)
        else:
            r = small_engine.flow(pc1, pc2, seed=i, all_levels=True)
            assert len(r.levels) == 3
        if i == 19:
            base = rss_kib()
    growth = rss_kib() - base
    assert growth < RSS_TOLERANCE_KIB, f"RSS grew {growth} KiB over {CALLS - 20} calls"


def test_two_threads_sharing_one_engine_give_the_serial_results(small_engine):
    pairs = [(cloud(10 + k, 8000).astype(np.float32), cloud(20 + k, 8000).astype(np.float32)) for k in range(4)]
    serial = [small_engine.flow(a, b, seed=k).flow for k, (a, b) in enumerate(pairs)]
    results, errors = {}, []

    def work(ks):
        try:
            for k in ks:
                results[k] = small_engine.flow(*pairs[k], seed=k).flow
        except Exception as e:  # surfaced below: a thread's exception is otherwise lost
            errors.append(e)

    threads = [threading.Thread(target=work, args=(ks,)) for ks in ([0, 2], [1, 3])]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert all(same_bits(results[k], serial[k]) for k in range(4))
    assert not same_bits(serial[0], serial[1]), "different pairs, different flow"


def test_the_gil_is_released_during_a_pass(small_engine):
    a, b = cloud(30, 8000), cloud(31, 8000)
    started, done, span = threading.Event(), threading.Event(), []

    def work():
        started.set()
        t0 = time.monotonic()
        small_engine.flow(a, b)
        span.extend([t0, time.monotonic()])
        done.set()

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    seen = []  # when this thread ran: it can only while the pass does not hold the GIL
    while not done.is_set():
        seen.append(time.monotonic())
        for _ in range(200):
            pass
    t.join()
    t0, t1 = span
    inside = [t0] + [s for s in seen if t0 < s < t1] + [t1]
    longest_gap = max(b - a for a, b in zip(inside, inside[1:]))
    assert longest_gap < 0.5 * (t1 - t0), f"main thread stalled {longest_gap:.3f} s of a {t1 - t0:.3f} s pass"
