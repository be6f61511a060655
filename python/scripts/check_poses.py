"""Do a sequence's ground-truth poses agree with its scans? For each pair (i, i+g) of a
KITTI-layout folder, point-to-plane ICP starts from the poses' own transform and prints
where the scans' geometry settles: if the poses are right, ICP stays (ratio ~1.00).

    python python/scripts/check_poses.py data/kitti-00 [--gaps 1,2,3] [--json out.json]
    python python/scripts/check_poses.py SIM --velodyne-poses      # simulator output

Why: the flow's truth in `halflow eval` and tests/default_weights.rs is the poses'
ego-motion, so a pose error counts as flow error. On the shipped KITTI frames 0-3 the
scans settle at 0.80-0.84 of the poses' translation at every gap (0.69 of 0.86 m per
frame), in every 45-degree sector alone, and the walls facing the motion alone
(--walls, a 1-D fit with no ICP) put it at 0.79-0.84; on simulator output (exact truth)
at 1.00. The scans are right: KITTI's published poses for frames 0-13 of sequence 00
are a constant-velocity fill-in (a 0.859-0.860 m step every frame), and
data/kitti-00/poses-scans.txt holds the scans' own motion (data/kitti-00/README.md).
Registration benchmarks on KITTI refine its poses with ICP for the same reason.

Points: ground removed (z > --ground in the Velodyne frame, near `halflow flow`'s
-1.35 m) and horizontal range 3 m .. --max-range all round the sensor (`halflow flow`
keeps only what is ahead; ICP is better constrained by the whole ring), not voxelised. ICP: the
point-to-plane variant of baseline_odometry.py, --max-corr gating, --iters iterations.
Poses: KITTI camera-0 poses with calib.txt's Tr (as KITTI ground truth), or with
--velodyne-poses Velodyne-frame poses (the simulator's poses.txt).
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline_odometry import icp, pca_normals, pca_normals_flatness, read_scan  # noqa: E402  (one ICP and reader for both scripts)


def read_poses(path):
    """KITTI pose file -> list of 4x4 matrices."""
    rows = [np.array(line.split(), float) for line in Path(path).read_text().splitlines() if line.strip()]
    bad = [k for k, r in enumerate(rows) if r.size != 12 or not np.isfinite(r).all()]
    if bad:
        sys.exit(f"error: {path}: line {bad[0] + 1} is not 12 finite numbers")
    return [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in rows]


def read_tr(path):
    """calib.txt's Tr (Velodyne -> camera 0) as 4x4."""
    for line in Path(path).read_text().splitlines():
        if line.startswith("Tr:"):
            v = np.array(line.split()[1:], float)
            if v.size == 12:
                return np.vstack([v.reshape(3, 4), [0, 0, 0, 1]])
    sys.exit(f"error: {path}: no 'Tr:' line with 12 numbers")


def static_motion(poses, tr, i, j):
    """The transform taking static points of scan i (Velodyne) to scan j's coordinates."""
    m = np.linalg.inv(poses[j]) @ poses[i]
    return m if tr is None else np.linalg.inv(tr) @ m @ tr


def region(pts, ground, max_range):
    """Points above the ground and 3 m .. max_range away horizontally, all round."""
    r = np.linalg.norm(pts[:, :2], axis=1)
    return pts[(pts[:, 2] > ground) & (r > 3.0) & (r < max_range)]


def settle(src, tgt, init, max_corr=0.5, iters=40, normal_k=10):
    """Point-to-plane ICP of src onto tgt from `init`: where the geometry puts the motion."""
    tree = cKDTree(tgt)
    return icp(src, tgt, tree, pca_normals(tgt, tree, normal_k), init, max_corr, iters, 1e-7)


SCALES = np.arange(0.5, 1.5001, 0.01)  # the per-sector search grid


def sector_scales(src, tgt, truth, sectors, scales=SCALES):
    """Per azimuth sector of src alone: the scale s of the poses' translation that brings
    the sector closest to tgt (mean nearest distance, each capped at 0.2 m). One sector
    sees only part of the scene, so agreement across sectors rules out one bad region."""
    tree = cKDTree(tgt)
    az = np.degrees(np.arctan2(src[:, 1], src[:, 0]))
    width = 360.0 / sectors
    out = []
    for k in range(sectors):
        pts = src[(az >= -180 + k * width) & (az < -180 + (k + 1) * width)]
        if len(pts) < 200:
            out.append(float("nan"))
            continue
        rotated = pts @ truth[:3, :3].T
        cost = [np.minimum(tree.query(rotated + s * truth[:3, 3])[0], 0.2).mean() for s in scales]
        out.append(float(scales[int(np.argmin(cost))]))
    return out


def facing_walls_scale(src, tgt, truth, min_facing=0.85, max_dist=0.25, iters=40, normal_k=16):
    """The scale s of the poses' translation that the surfaces facing it agree on.

    A 1-D fit along the translation, kept to target points on flat patches whose normal
    is within acos(min_facing) of it (walls across the road for forward motion). Those
    pin the shift down directly: the road and walls along it, where a spinning
    sensor's rings move with the sensor, take no part, so this does not share ICP's
    pull towards zero motion on them. Returns (scale, points used)."""
    tree = cKDTree(tgt)
    normals, flatness = pca_normals_flatness(tgt, tree, normal_k)
    flat = flatness < 0.02
    t = truth[:3, 3]
    length = np.linalg.norm(t)
    if length < 1e-6:
        return float("nan"), 0
    u = t / length
    rotated = src @ truth[:3, :3].T
    s, used = 1.0, 0
    for _ in range(iters):
        dist, k = tree.query(rotated + s * t)
        n = normals[k]
        along = n @ u
        keep = (dist < max_dist) & flat[k] & (np.abs(along) > min_facing)
        used = int(keep.sum())
        if used < 20:
            return float("nan"), used
        res = np.einsum("ij,ij->i", n[keep], rotated[keep] + s * t - tgt[k[keep]])
        # res is linear in s with slope (n . t): one least-squares step
        slope = along[keep] * length
        step = -float(res @ slope) / float(slope @ slope)
        s += step
        if abs(step) < 1e-5:
            break
    return float(s), used


def compare(truth, found):
    """Ratio of translation lengths, their distance (m) and the rotation difference (deg)."""
    tt, tf = truth[:3, 3], found[:3, 3]
    d = truth[:3, :3].T @ found[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1.0, 1.0)))
    ratio = float(np.linalg.norm(tf) / np.linalg.norm(tt)) if np.linalg.norm(tt) > 1e-6 else float("nan")
    return {"ratio": ratio, "shift_m": float(np.linalg.norm(tf - tt)), "rotation_deg": float(angle)}


def scan_files(folder):
    sub = folder / "velodyne"
    d = sub if sub.is_dir() else folder
    return sorted(p for p in d.iterdir() if p.suffix.lower() == ".bin")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="KITTI layout: .bin scans (or velodyne/), poses.txt, calib.txt")
    ap.add_argument("--gaps", default="1", help="comma list of frame gaps g: pairs (i, i+g)")
    ap.add_argument("--start", type=int, default=0, help="first scan i of the pairs")
    ap.add_argument("--limit", type=int, default=20, help="at most this many pairs per gap (0: all)")
    ap.add_argument("--velodyne-poses", action="store_true", help="poses.txt is in the Velodyne frame (no Tr)")
    ap.add_argument("--ground", type=float, default=-1.4, help="drop points below this z (m, Velodyne frame)")
    ap.add_argument("--max-range", type=float, default=35.0, help="drop points farther than this (m)")
    ap.add_argument("--max-corr", type=float, default=0.5, help="ICP max correspondence distance in m")
    ap.add_argument("--sectors", type=int, default=0, help="also fit the translation's scale per azimuth sector")
    ap.add_argument("--walls", action="store_true",
                    help="also fit the translation's scale on the surfaces facing it alone (no ICP)")
    ap.add_argument("--json", type=Path, help="also write every pair's numbers here")
    a = ap.parse_args()

    if not a.folder.is_dir():
        sys.exit(f"error: {a.folder}: not a folder")
    files = scan_files(a.folder)
    poses = read_poses(a.folder / "poses.txt")
    tr = None if a.velodyne_poses else read_tr(a.folder / "calib.txt")
    if len(poses) < len(files):
        sys.exit(f"error: {a.folder / 'poses.txt'}: {len(poses)} poses for {len(files)} scans")
    try:
        gaps = [int(g) for g in a.gaps.split(",")]
    except ValueError:
        sys.exit(f"error: --gaps {a.gaps!r}: expected a comma list of integers")

    def load(k):
        return region(read_scan(files[k], 0.0, np.inf, False), a.ground, a.max_range)

    rows = []
    for g in gaps:
        pairs = [(i, i + g) for i in range(a.start, len(files)) if 0 <= i + g < len(files) and g != 0]
        for i, j in pairs[: a.limit or None]:
            truth = static_motion(poses, tr, i, j)
            src, tgt = load(i), load(j)
            found = settle(src, tgt, truth, a.max_corr)
            row = {"i": i, "j": j, "poses_t": truth[:3, 3].tolist(), "scans_t": found[:3, 3].tolist()}
            row.update(compare(truth, found))
            rows.append(row)
            print(f"{i} -> {j}: poses {np.round(truth[:3, 3], 3)}, scans {np.round(found[:3, 3], 3)}: "
                  f"ratio {row['ratio']:.3f}, {row['shift_m']:.3f} m apart, {row['rotation_deg']:.2f} deg", flush=True)
            if a.sectors:
                row["sector_scales"] = sector_scales(src, tgt, truth, a.sectors)
                print("  per sector, scale of the poses' translation:", " ".join(f"{v:.2f}" for v in row["sector_scales"]))
            if a.walls:
                row["walls_scale"], used = facing_walls_scale(src, tgt, truth)
                print(f"  surfaces facing the motion ({used} points): scale {row['walls_scale']:.3f} "
                      f"of the poses' translation")
    if not rows:
        sys.exit(f"error: {a.folder}: no pairs for gaps {a.gaps}")
    ratios = np.array([r["ratio"] for r in rows])
    print(f"{len(rows)} pairs: translation ratio scans / poses median {np.nanmedian(ratios):.3f} "
          f"(min {np.nanmin(ratios):.3f}, max {np.nanmax(ratios):.3f})")
    if a.json:
        a.json.write_text(json.dumps({"pairs": rows, "median_ratio": float(np.nanmedian(ratios))}, indent=1))


if __name__ == "__main__":
    main()
