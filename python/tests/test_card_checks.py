"""python/scripts/motion_kept.py and kitti_flow_checks.py: the model card's per-frame
motion and flow-against-motion numbers."""
import numpy as np
import pytest

pytest.importorskip("scipy")
from kitti_flow_checks import mean_flow_distance, median_epe, rigid_flow  # python/scripts
from motion_kept import motion_kept


def pose(x, y, yaw_deg):
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 3] = x, y
    return m


def drive(step, yaws):
    """Poses of a car moving `step` m forward each frame, turning yaws[k] deg in frame k."""
    out = [np.eye(4)]
    for yaw in yaws:
        out.append(out[-1] @ pose(step, 0.0, yaw))
    return out


YAWS = [0.0] * 10 + [2.0] * 10 + [0.1] * 5 + [-3.0] * 10


def test_the_truth_keeps_everything():
    r = motion_kept(drive(1.0, YAWS), drive(1.0, YAWS))
    assert r["forward_kept_pct"] == pytest.approx(100.0)
    assert r["turns_kept_pct"] == pytest.approx(100.0)
    assert r["turn_frames"] == 20  # the 0.1-degree frames are not turns
    assert r["left_short_deg"] == pytest.approx(0.0, abs=1e-9)


def test_short_steps_and_half_turns_are_read_as_such():
    est = drive(0.9, [y / 2 for y in YAWS])
    r = motion_kept(est, drive(1.0, YAWS))
    assert r["forward_kept_pct"] == pytest.approx(90.0, abs=0.01)
    assert r["turns_kept_pct"] == pytest.approx(50.0, abs=0.01)
    assert r["left_short_deg"] == pytest.approx(1.0, abs=1e-6)
    assert r["right_short_deg"] == pytest.approx(1.5, abs=1e-6)


def test_a_turn_the_wrong_way_counts_against():
    r = motion_kept(drive(1.0, [-y for y in YAWS]), drive(1.0, YAWS))
    assert r["turns_kept_pct"] == pytest.approx(-100.0)


def test_too_short_is_an_error():
    with pytest.raises(ValueError):
        motion_kept([np.eye(4)], [np.eye(4), np.eye(4)])


def test_flow_against_a_motion():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-20, 20, (500, 3))
    motion = pose(0.7, 0.1, 1.5)
    exact = rigid_flow(motion, pts)
    assert np.allclose(exact, pts @ motion[:3, :3].T + motion[:3, 3] - pts)
    assert mean_flow_distance(exact, pts, motion) == pytest.approx(0.0, abs=1e-12)
    assert median_epe(exact, pts, motion) == pytest.approx(0.0, abs=1e-12)
    shifted = exact + [0.0, 0.0, 0.05]
    assert mean_flow_distance(shifted, pts, motion) == pytest.approx(0.05)
    assert median_epe(shifted, pts, motion) == pytest.approx(0.05)
    assert median_epe(np.zeros_like(exact), pts, np.eye(4)) == 0.0
