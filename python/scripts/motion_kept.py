"""How much of each frame's motion an odometry estimate keeps, against ground truth
(KITTI pose files in the same frame, e.g. `halflow odometry` output and the
simulator's Velodyne-frame poses.txt):

- forward kept: the sum of the estimate's forward (x) steps over the truth's (%);
- turns kept: over the frames where the truth turns more than --turn degrees, the
  estimate's yaw in the truth's direction over the truth's |yaw| (%);
- left / right short: how many degrees per frame each left / right turn frame falls
  short of the truth on average (positive: turns too little).

t_err (score-poses) says how far off the path ends up; these say why: a network
that under-reads the step or the turn drifts the same way every frame.

    python python/scripts/motion_kept.py EST.txt GT.txt [--turn 0.5] [--json out.json]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_poses import read_poses  # noqa: E402


def steps(poses):
    """Per-frame relative motions (4x4) of a pose list."""
    return [np.linalg.inv(a) @ b for a, b in zip(poses, poses[1:])]


def yaw_deg(m):
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def motion_kept(est, gt, turn_deg=0.5):
    """The numbers above for two pose lists (compared over their common length)."""
    n = min(len(est), len(gt))
    if n < 2:
        raise ValueError("needs at least 2 poses in each")
    e, g = steps(est[:n]), steps(gt[:n])
    fe, fg = np.array([m[0, 3] for m in e]), np.array([m[0, 3] for m in g])
    ye, yg = np.array([yaw_deg(m) for m in e]), np.array([yaw_deg(m) for m in g])
    turn = np.abs(yg) > turn_deg
    left, right = turn & (yg > 0), turn & (yg < 0)
    nan = float("nan")
    return {
        "forward_kept_pct": float(100 * fe.sum() / fg.sum()) if fg.sum() != 0 else nan,
        "turns_kept_pct": float(100 * (np.sign(yg[turn]) * ye[turn]).sum() / np.abs(yg[turn]).sum())
        if turn.any() else nan,
        "turn_frames": int(turn.sum()),
        "left_short_deg": float((yg[left] - ye[left]).mean()) if left.any() else nan,
        "right_short_deg": float((ye[right] - yg[right]).mean()) if right.any() else nan,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("est", type=Path, help="estimated poses (KITTI format)")
    ap.add_argument("gt", type=Path, help="ground-truth poses, same frame")
    ap.add_argument("--turn", type=float, default=0.5, help="degrees per frame that count as a turn")
    ap.add_argument("--json", type=Path, help="write the numbers here too")
    a = ap.parse_args()
    try:
        r = motion_kept(read_poses(a.est), read_poses(a.gt), a.turn)
    except ValueError as e:
        sys.exit(f"error: {a.est}: {e}")
    print(f"{a.est.name}: forward kept {r['forward_kept_pct']:.1f} %, turns kept {r['turns_kept_pct']:.1f} % "
          f"({r['turn_frames']} frames), left / right short {r['left_short_deg']:.3f} / "
          f"{r['right_short_deg']:.3f} deg/frame")
    if a.json:
        a.json.write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
