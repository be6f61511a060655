"""python/scripts/check_poses.py: ICP from the poses' own transform stays where the
scans agree with the poses and finds the scale when they do not."""
import numpy as np
import pytest

pytest.importorskip("scipy")
from check_poses import compare, facing_walls_scale, region, sector_scales, settle  # python/scripts


def box_surfaces(rng, n_boxes=40, per_box=400):
    """Points on the faces of random upright boxes around the origin (a street's clutter)."""
    out = []
    for _ in range(n_boxes):
        r, phi = rng.uniform(5, 25), rng.uniform(-np.pi, np.pi)
        centre = np.array([r * np.cos(phi), r * np.sin(phi), 0.0])
        size = rng.uniform([0.4, 0.4, 1.0], [3.0, 3.0, 3.0])
        yaw = rng.uniform(0, np.pi)
        u = rng.uniform(-0.5, 0.5, (per_box, 3)) * size
        face = rng.integers(0, 2, per_box)  # pin x or y to a face: vertical faces only
        sign = rng.choice([-0.5, 0.5], per_box)
        u[face == 0, 0] = sign[face == 0] * size[0]
        u[face == 1, 1] = sign[face == 1] * size[1]
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        out.append(u @ rot.T + centre + [0, 0, 0.2])
    return np.vstack(out)


def scan_pair(shift):
    """Two independent samplings of one static scene, the sensor moved by `shift` (x)."""
    rng = np.random.default_rng(7)
    scene_seed = rng.integers(1 << 31)
    a = box_surfaces(np.random.default_rng(scene_seed))
    b = box_surfaces(np.random.default_rng(scene_seed))  # same boxes ...
    jitter = np.random.default_rng(3)
    a = a + jitter.normal(0, 0.01, a.shape)  # ... resampled points with range noise
    b = b + jitter.normal(0, 0.01, b.shape)
    b = b[jitter.permutation(len(b))[: len(b) * 9 // 10]]
    motion = np.eye(4)
    motion[0, 3] = -shift  # static points of scan a, in scan b's coordinates
    return region(a, -1.4, 35.0), region(b - [shift, 0, 0], -1.4, 35.0), motion


def test_icp_from_correct_poses_stays_there():
    src, tgt, truth = scan_pair(0.8)
    got = compare(truth, settle(src, tgt, truth))
    assert abs(got["ratio"] - 1) < 0.02 and got["shift_m"] < 0.03, got
    scales = sector_scales(src, tgt, truth, 4)
    assert all(abs(s - 1) <= 0.03 for s in scales), scales


def test_poses_with_a_too_long_translation_are_found():
    # The poses claim 1.0 m where the scans moved 0.8 m: ICP started at the claim
    # settles at 0.8 (ratio 0.8), and every sector says the same.
    src, tgt, _ = scan_pair(0.8)
    claim = np.eye(4)
    claim[0, 3] = -1.0
    got = compare(claim, settle(src, tgt, claim))
    assert abs(got["ratio"] - 0.8) < 0.02, got
    scales = sector_scales(src, tgt, claim, 4)
    assert all(abs(s - 0.8) <= 0.03 for s in scales), scales


def test_the_surfaces_facing_the_motion_measure_its_length():
    # Right poses: scale 1; poses claiming 1.0 m where the scans moved 0.8 m: 0.8.
    src, tgt, truth = scan_pair(0.8)
    scale, used = facing_walls_scale(src, tgt, truth)
    assert abs(scale - 1) < 0.01 and used > 100, (scale, used)
    claim = np.eye(4)
    claim[0, 3] = -1.0
    scale, _ = facing_walls_scale(src, tgt, claim)
    assert abs(scale - 0.8) < 0.01, scale


def test_no_surface_facing_the_motion_gives_no_answer():
    # Walls along the motion only (a corridor): nothing pins the shift down.
    rng = np.random.default_rng(5)
    wall = np.column_stack([rng.uniform(-20, 20, 4000), np.full(4000, 6.0), rng.uniform(-1, 3, 4000)])
    both = np.vstack([wall, wall * [1, -1, 1]])
    truth = np.eye(4)
    truth[0, 3] = -0.8
    scale, used = facing_walls_scale(both, both + [-0.8, 0, 0], truth)
    assert np.isnan(scale) and used < 20, (scale, used)
