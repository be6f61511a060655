"""Classical LiDAR odometry baselines on a folder of KITTI Velodyne scans, written as
KITTI pose files for `halflow score-poses` (the metric is NOT re-implemented here).

    python python/scripts/baseline_odometry.py sim/velodyne --out-dir baselines \
        [--methods p2p,p2pl,kiss] [--limit N] [--gt sim/poses.txt]
    halflow score-poses baselines/p2p.txt --gt sim/poses.txt

Output convention (the same as `halflow odometry` without --calib and as the
simulator's poses.txt): one line per scan, 12 numbers (row-major top 3x4 of
world_from_velodyne_k), Velodyne frame, first pose the identity.

Methods (all frame-to-frame except KISS-ICP, which is its own frame-to-map pipeline):
  p2p   point-to-point ICP: numpy + scipy cKDTree, closed-form SVD (Kabsch) per iteration.
  p2pl  point-to-plane ICP: linearised 6-DoF least squares per iteration; target normals
        by PCA over the k nearest neighbours (--normal-k, default 10).
  kiss  KISS-ICP (pip install kiss-icp), its Python API `kiss_icp.kiss_icp.KissICP` with
        the package's default config (`kiss_icp.config.load_config(None)`), data.max_range
        = --max-range (100 m, as KITTI), voxel size max_range / 100 as the default config
        derives it, one registration thread. Scans carry no per-point timestamps (as
        kiss-icp's own KITTI loader), so no deskewing.

Both ICPs: both scans voxel-downsampled (--voxel, default 0.5 m, the centroid of each
voxel), range-cropped to --min-range..--max-range; scan k+1 (source) is aligned to
scan k (target), which gives the increment velo_k_from_velo_{k+1} directly; the
initial guess is the previous increment (constant velocity; identity for the first
pair); correspondences are nearest neighbours closer than --max-corr (default 1.0 m);
at most --iters (default 50) iterations, stopping when an update moves less than
--tol (default 1e-6: rotation angle in rad + translation in m).

--kitti-correction rotates every point up by 0.205 deg of elevation (KITTI's known
intrinsic bias, kiss-icp's correct_kitti_scan) for all methods: use it on real KITTI
scans or simulator output made with --kitti-bias, not on plain simulator output.
"""
import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # halflow_ref without an install
from halflow_ref.lidar import read_velodyne  # noqa: E402
from halflow_ref.metrics import rigid_fit  # noqa: E402

METHODS = ("p2p", "p2pl", "kiss")


# ----------------------------------------------------------------- scans and files


def read_scan(path, min_range, max_range, kitti_correction):
    """KITTI .bin (x, y, z, reflectance float32) -> (N, 3) float64, finite and range-cropped."""
    try:
        pts = read_velodyne(path).astype(np.float64)
    except ValueError as e:
        sys.exit(f"error: {e}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    if kitti_correction:
        pts = correct_kitti_elevation(pts)
    r = np.linalg.norm(pts, axis=1)
    return pts[(r > min_range) & (r <= max_range)]


def correct_kitti_elevation(pts, degrees=0.205):
    """Each point rotated by `degrees` towards +z in its vertical plane (kiss-icp's correct_kitti_scan)."""
    theta = np.radians(degrees)
    cross_norm = np.linalg.norm(pts[:, :2], axis=1)  # |p x z|
    ok = cross_norm > 1e-9
    up = np.zeros_like(pts)  # (p x z) x p / |p x z| = (z |p|^2 - p p_z) / |p x z|
    sq = (pts**2).sum(axis=1)
    up[ok] = (np.array([0.0, 0.0, 1.0]) * sq[ok, None] - pts[ok] * pts[ok, 2:3]) / cross_norm[ok, None]
    return pts * np.cos(theta) + up * np.sin(theta)


def write_poses(path, poses):
    """KITTI pose file, written to a temp file then renamed (no partial output)."""
    tmp = Path(str(path) + ".tmp")
    with open(tmp, "w") as f:
        for p in poses:
            f.write(" ".join(f"{v:.16e}" for v in p[:3, :4].ravel()) + "\n")
    os.replace(tmp, path)


def voxel_down(pts, voxel):
    """Centroid of the points in each occupied voxel."""
    keys = np.floor(pts / voxel).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = np.zeros((counts.size, 3))
    np.add.at(out, inv, pts)
    return out / counts[:, None]


# ------------------------------------------------------------------------ geometry


def rodrigues(w):
    """Rotation matrix of the rotation vector w."""
    angle = np.linalg.norm(w)
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def kabsch(src, dst):
    """The rigid 4x4 T minimising sum |T src - dst|^2 (halflow_ref's closed form)."""
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rigid_fit(src, dst)
    return t


def update_size(t):
    """Rotation angle (rad) + translation length (m) of a 4x4 update."""
    angle = np.arccos(np.clip((np.trace(t[:3, :3]) - 1) / 2, -1.0, 1.0))
    return angle + np.linalg.norm(t[:3, 3])


def pca_normals(pts, tree, k):
    """Unit normal per point: the smallest-eigenvalue eigenvector of its k-neighbour covariance."""
    return pca_normals_flatness(pts, tree, k)[0]


def pca_normals_flatness(pts, tree, k):
    """pca_normals, and per point the smallest eigenvalue's share of the three (0: a plane)."""
    _, idx = tree.query(pts, k=min(k, len(pts)))
    nb = pts[idx]  # (N, k, 3)
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    vals, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    return vecs[:, :, 0], vals[:, 0] / np.maximum(vals.sum(axis=1), 1e-12)


# ----------------------------------------------------------------------------- ICP


def icp(src, tgt, tree, normals, init, max_corr, iters, tol):
    """Aligns src to tgt from `init`; point-to-plane when `normals` (of tgt) is given."""
    t = init.copy()
    for _ in range(iters):
        moved = src @ t[:3, :3].T + t[:3, 3]
        dist, idx = tree.query(moved, distance_upper_bound=max_corr)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            break  # too few correspondences: keep the current estimate
        s, q = moved[ok], tgt[idx[ok]]
        if normals is None:
            step = kabsch(s, q)
        else:
            n = normals[idx[ok]]
            jac = np.hstack([np.cross(s, n), n])  # d residual / d (rotation vector, translation)
            res = ((s - q) * n).sum(axis=1)
            x = np.linalg.lstsq(jac, -res, rcond=None)[0]
            step = np.eye(4)
            step[:3, :3], step[:3, 3] = rodrigues(x[:3]), x[3:]
        t = step @ t
        if update_size(step) < tol:
            break
    return t


def run_icp(files, a, plane, progress):
    poses, inc = [np.eye(4)], np.eye(4)
    prev = voxel_down(read_scan(files[0], a.min_range, a.max_range, a.kitti_correction), a.voxel)
    for k, f in enumerate(files[1:], start=1):
        tree = cKDTree(prev)
        normals = pca_normals(prev, tree, a.normal_k) if plane else None
        cur = voxel_down(read_scan(f, a.min_range, a.max_range, a.kitti_correction), a.voxel)
        inc = icp(cur, prev, tree, normals, inc, a.max_corr, a.iters, a.tol)
        poses.append(poses[-1] @ inc)
        prev = cur
        progress(k)
    return poses


def run_kiss(files, a, progress):
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    cfg = load_config(None)
    cfg.data.max_range, cfg.data.min_range = a.max_range, a.min_range
    cfg.mapping.voxel_size = a.max_range / 100.0  # what load_config derives from max_range
    cfg.registration.max_num_threads = 1  # modest CPU use; the result does not depend on it
    odom = KissICP(config=cfg)
    poses = []
    for k, f in enumerate(files):
        odom.register_frame(read_scan(f, 0.0, np.inf, a.kitti_correction), np.array([]))
        poses.append(odom.last_pose.copy())
        progress(k)
    first_inv = np.linalg.inv(poses[0])  # KISS-ICP starts at the identity; make sure
    return [first_inv @ p for p in poses]


# ---------------------------------------------------------------------------- main


def score(halflow, est, gt):
    """`halflow score-poses`: the one implementation of the KITTI metric."""
    out = subprocess.run([halflow, "score-poses", str(est), "--gt", str(gt)], capture_output=True, text=True)
    if out.returncode:
        print(out.stderr.strip(), file=sys.stderr)
        return
    print(out.stdout.strip())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scans", type=Path, help="folder of KITTI Velodyne .bin scans (e.g. SIM/velodyne)")
    ap.add_argument("--out-dir", type=Path, default=Path("baselines"), help="pose files go here as METHOD.txt")
    ap.add_argument("--methods", default="p2p,p2pl,kiss", help="comma list of p2p, p2pl, kiss")
    ap.add_argument("--limit", type=int, default=0, help="only the first N scans (0: all)")
    ap.add_argument("--voxel", type=float, default=0.5, help="ICP voxel size in m")
    ap.add_argument("--max-corr", type=float, default=1.0, help="ICP max correspondence distance in m")
    ap.add_argument("--iters", type=int, default=50, help="ICP max iterations per pair")
    ap.add_argument("--tol", type=float, default=1e-6, help="ICP convergence: update angle (rad) + shift (m)")
    ap.add_argument("--normal-k", type=int, default=10, help="neighbours for point-to-plane PCA normals")
    ap.add_argument("--min-range", type=float, default=0.0, help="drop points closer than this (m)")
    ap.add_argument("--max-range", type=float, default=100.0, help="drop points farther than this (m)")
    ap.add_argument("--kitti-correction", action="store_true", help="undo KITTI's 0.205 deg elevation bias")
    ap.add_argument("--gt", type=Path, help="score each output with `halflow score-poses` against these poses")
    ap.add_argument("--halflow", default=os.environ.get("HALFLOW", "halflow"), help="halflow binary for --gt")
    a = ap.parse_args()

    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        sys.exit(f"error: --methods: unknown {bad} (choose from {', '.join(METHODS)})")
    if not a.scans.is_dir():
        sys.exit(f"error: {a.scans}: not a folder")
    files = sorted(p for p in a.scans.iterdir() if p.suffix.lower() == ".bin")
    if a.limit:
        files = files[: a.limit]
    if len(files) < 2:
        sys.exit(f"error: {a.scans}: needs at least 2 .bin scans, found {len(files)}")
    if a.gt is not None and shutil.which(a.halflow) is None and not Path(a.halflow).is_file():
        sys.exit(f"error: {a.halflow}: halflow binary not found (set --halflow or HALFLOW)")
    a.out_dir.mkdir(parents=True, exist_ok=True)
    gt = a.gt
    if gt is not None:
        lines = [l for l in gt.read_text().splitlines() if l.strip()]
        if len(lines) < len(files):
            sys.exit(f"error: {gt}: {len(lines)} poses for {len(files)} scans")
        if len(lines) > len(files):  # --limit: score against the matching prefix
            gt = a.out_dir / f"gt-first-{len(files)}.txt"
            gt.write_text("\n".join(lines[: len(files)]) + "\n")

    print(f"{len(files)} scans from {a.scans}; methods {', '.join(methods)}")
    for m in methods:
        start = time.perf_counter()

        def progress(k, m=m, start=start):
            if k and k % 100 == 0:
                print(f"  {m}: {k}/{len(files) - 1} pairs, {time.perf_counter() - start:.1f} s", flush=True)

        if m == "kiss":
            poses = run_kiss(files, a, progress)
        else:
            poses = run_icp(files, a, m == "p2pl", progress)
        secs = time.perf_counter() - start
        out = a.out_dir / f"{m}.txt"
        write_poses(out, poses)
        print(f"{m}: wrote {out} ({len(poses)} poses) in {secs:.1f} s, {1000 * secs / (len(files) - 1):.0f} ms/pair")
        if gt is not None:
            score(a.halflow, out, gt)


if __name__ == "__main__":
    main()
