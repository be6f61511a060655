"""The default-weights checks on a KITTI-layout folder, measured through
`halflow flow` (the engine, not the reference), for several sampling seeds:

- same scan twice (0 -> 0): median |flow| of the kept points (truth: 0);
- reversed pair (1 -> 0): distance of the mean flow from the mean rigid flow of the
  inverse ego-motion, from poses.txt and from the scans' own motion;
- every kept point of the pairs (i, i+1): median EPE3D against the scans' motion and
  against the poses'.

Kept points: the finite rows of `halflow flow`'s output (ahead of the sensor, ground
removed). The scans' motion: point-to-plane ICP from the poses' transform
(check_poses.settle), since the shipped frames' scans settle at 0.80 of the poses'
translation (check_poses.py says why that matters).

    python python/scripts/kitti_flow_checks.py data/kitti-00 [--weights W] [--seeds 0,1,2] [--json out.json]
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_odometry import read_scan, read_velodyne  # noqa: E402
from check_poses import read_poses, read_tr, region, scan_files, settle, static_motion  # noqa: E402


def rigid_flow(motion, pts):
    """Flow of static points `pts` under the 4x4 `motion`."""
    return pts @ motion[:3, :3].T + motion[:3, 3] - pts


def mean_flow_distance(flow, pts, motion):
    """How far the mean flow is from the mean rigid flow of `motion` (m)."""
    return float(np.linalg.norm(flow.mean(0) - rigid_flow(motion, pts).mean(0)))


def median_epe(flow, pts, motion):
    """Median end-point error of `flow` against the rigid flow of `motion` (m)."""
    return float(np.median(np.linalg.norm(flow - rigid_flow(motion, pts), axis=1)))


def kept_flow(halflow, src, tgt, seed, weights):
    """`halflow flow src tgt`: (points, flow) of the rows it kept (finite flow)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "flow.npy"
        args = [halflow, "flow", str(src), str(tgt), "-o", str(out), "--seed", str(seed)]
        if weights:
            args += ["--weights", str(weights)]
        subprocess.run(args, check=True, capture_output=True)
        flow = np.load(out).astype(float)
    pts = read_velodyne(src).astype(float)  # row k of the flow is row k of the scan
    if len(pts) != len(flow):
        sys.exit(f"error: {src}: {len(pts)} points but {len(flow)} flow rows")
    kept = np.isfinite(flow).all(1)
    return pts[kept], flow[kept]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="KITTI layout: .bin scans (or velodyne/), poses.txt, calib.txt")
    ap.add_argument("--halflow", default="target/release/halflow", help="the engine's binary")
    ap.add_argument("--weights", help="weights file (default: the built-in weights)")
    ap.add_argument("--seeds", default="0,1,2", help="comma list of `halflow flow --seed` values")
    ap.add_argument("--json", type=Path, help="write the numbers here too")
    a = ap.parse_args()
    files = scan_files(a.folder)
    if len(files) < 2:
        sys.exit(f"error: {a.folder}: needs at least 2 .bin scans")
    poses, tr = read_poses(a.folder / "poses.txt"), read_tr(a.folder / "calib.txt")
    scans = [region(read_scan(f, 0.0, np.inf, False), -1.4, 35.0) for f in files]
    pairs = [(0, 0), (1, 0)] + [(i, i + 1) for i in range(len(files) - 1)]
    truth = {}
    for i, j in pairs:
        by_poses = static_motion(poses, tr, i, j)
        truth[i, j] = (by_poses, by_poses if i == j else settle(scans[i], scans[j], by_poses))
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = []
    for seed in seeds:
        flows = {(i, j): kept_flow(a.halflow, files[i], files[j], seed, a.weights) for i, j in pairs}
        pts, flow = flows[0, 0]
        row = {"seed": seed, "same_scan_median": float(np.median(np.linalg.norm(flow, axis=1)))}
        pts, flow = flows[1, 0]
        row["reversed_vs_poses"] = mean_flow_distance(flow, pts, truth[1, 0][0])
        row["reversed_vs_scans"] = mean_flow_distance(flow, pts, truth[1, 0][1])
        forward = [k for k in pairs if k[1] == k[0] + 1]
        for name, which in (("kept_vs_scans", 1), ("kept_vs_poses", 0)):
            row[name] = float(np.mean([median_epe(flows[k][1], flows[k][0], truth[k][which]) for k in forward]))
        rows.append(row)
        print(f"seed {seed}: same scan {row['same_scan_median']:.4f} m; reversed pair vs poses "
              f"{row['reversed_vs_poses']:.4f}, vs scans {row['reversed_vs_scans']:.4f} m; every kept point "
              f"vs scans {row['kept_vs_scans']:.4f}, vs poses {row['kept_vs_poses']:.4f} m", flush=True)
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k != "seed"}
    print("mean over seeds: " + ", ".join(f"{k} {v:.4f}" for k, v in mean.items()))
    if a.json:
        a.json.write_text(json.dumps({"seeds": rows, "mean": mean}, indent=1))


if __name__ == "__main__":
    main()
