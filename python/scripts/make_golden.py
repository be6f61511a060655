"""Regenerates tests/golden/{ft3d,small}.safetensors (see tests/golden/README.md).

Inputs: KITTI odometry 00 frames 000000 / 000001 (shared fixtures), Velodyne
(x, y, z) -> network (y, z, x), kept 0 < z < 35 and y > -1.4, sampled with
halflow_ref.prepare(seed); weights: halflow_ref.random_weights(seed 1).
Run from the repo root: python python/scripts/make_golden.py [--fixtures DIR]
"""
import argparse
from pathlib import Path

import numpy as np

from halflow_ref import forward, prepare, write_safetensors
from halflow_ref.lidar import read_velodyne
from halflow_ref.random_weights import random_weights

REPO = Path(__file__).resolve().parents[2]
WEIGHTS_SEED = 1
CASES = {"ft3d": ("ft3d", 8192, 20240101), "small": (4096, 4096, 20240102)}  # name: (preset, N, sample seed)
FLOAT_NAMES = [
    "feat.pc1.l0", "feat.pc1.l1", "feat.pc1.l2", "feat.pc2.l0", "feat.pc2.l1", "feat.pc2.l2", "feat.pc2.l3",
    "emb_l2", "feat_l3", "feat_l4", "up_l3", "coarse_l3", "cv_l3", "fine_l3", "up_l2", "cv_l2", "fine_l2",
    "up_l1", "cv_l1", "fine_l1", "flow_l0", "flow_l1", "flow_l2", "flow_l3", "pc1", "pc2", "center",
]
# `small` keeps the layer-0 outputs (the only preset-dependent layer), one
# checkpoint per stage and the flows: the full list would double the golden size.
SMALL_FLOAT_NAMES = ["feat.pc1.l0", "feat.pc2.l0", "feat.pc1.l1", "emb_l2", "fine_l3", "fine_l2", "fine_l1",
                     "flow_l0", "flow_l1", "flow_l2", "flow_l3", "pc1", "pc2", "center"]
INDEX_NAMES = ["fps.pc1.l1", "fps.pc1.l2", "fps.pc2.l1", "fps.pc2.l2", "fps.pc2.l3", "fps.l3_flow", "fps.l4"]


def load_velodyne_as_net(path):
    """KITTI .bin -> network frame (y, z, x), kept 0 < z < 35 and y > -1.4."""
    v = read_velodyne(path)
    net = v[:, [1, 2, 0]]
    keep = (net[:, 2] > 0) & (net[:, 2] < 35) & (net[:, 1] > -1.4)
    return net[keep]


def fps_margin(xyz, npoint):
    """Smallest relative gap between the chosen and the runner-up distance over
    the FPS steps: how close an f32 implementation is to picking another point."""
    dist = np.full(len(xyz), np.inf)
    last, worst = 0, np.inf
    for _ in range(npoint - 1):
        d = xyz - xyz[last]
        dist = np.minimum(dist, (d * d).sum(1))
        top2 = np.partition(dist, -2)[-2:]
        worst = min(worst, (top2[1] - top2[0]) / top2[1])
        last = int(np.argmax(dist))
    return worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fixtures", default=str(REPO.parent / "shared" / "fixtures"))
    ap.add_argument("--out", default=str(REPO / "tests" / "golden"))
    a = ap.parse_args()
    fx = Path(a.fixtures)
    if not (fx / "kitti-odometry-00").is_dir():
        fx = Path("/work/shared/fixtures")
    c1 = load_velodyne_as_net(fx / "kitti-odometry-00" / "000000.bin")
    c2 = load_velodyne_as_net(fx / "kitti-odometry-00" / "000001.bin")
    print(f"filtered clouds: {len(c1)} and {len(c2)} points")
    w = random_weights(WEIGHTS_SEED)
    for case, (preset, n, seed) in CASES.items():
        pc1, pc2, i1, i2 = prepare(c1, c2, n, seed)
        r = forward(pc1, pc2, w, preset, intermediates=True)
        names = FLOAT_NAMES if case == "ft3d" else SMALL_FLOAT_NAMES
        t = {k: np.asarray(r[k], np.float32) for k in names}
        t.update({k: np.asarray(r[k], np.int32) for k in INDEX_NAMES})
        t["sample.idx1"], t["sample.idx2"] = i1.astype(np.int32), i2.astype(np.int32)
        meta = {"preset": str(preset), "n": str(n), "weights_seed": str(WEIGHTS_SEED), "sample_seed": str(seed),
                "source": "kitti-odometry-00 000000/000001, velodyne->net (y,z,x), 0<z<35, y>-1.4",
                "filtered_points": f"{len(c1)},{len(c2)}", "computed": "float64 halflow_ref, stored float32"}
        path = Path(a.out) / f"{case}.safetensors"
        write_safetensors(path, t, meta)
        margins = {k: fps_margin(r[src], npt) for k, src, npt in [
            ("fps.pc1.l1", "xyz.pc1.l0", 1024), ("fps.pc2.l1", "xyz.pc2.l0", 1024),
            ("fps.pc1.l2", "xyz.pc1.l1", 256), ("fps.pc2.l2", "xyz.pc2.l1", 256),
            ("fps.pc2.l3", "xyz.pc2.l2", 64), ("fps.l4", "xyz.pc1.l3", 16)]}
        print(f"{path}: {path.stat().st_size / 1e6:.2f} MB; flow rms " +
              " ".join(f"{k}={np.sqrt((r[k] ** 2).mean()):.4f}" for k in ("flow_l0", "flow_l1", "flow_l2", "flow_l3")))
        print("  min relative FPS gap: " + " ".join(f"{k}={v:.2e}" for k, v in margins.items()))


if __name__ == "__main__":
    main()
