import numpy as np
import pytest

from halflow_ref.metrics import project, scene_flow_metrics


def test_projection_ft3d_constants():
    uv = project(np.array([[1.0, 2.0, 10.0], [0.0, 0.0, 5.0]]))
    assert uv[0] == pytest.approx([(1 * -1050 + 479.5 * 10) / 10, (-2 * -1050 + 269.5 * 10) / 10])
    assert uv[1] == pytest.approx([479.5, 269.5])  # the optical axis hits the principal point


def test_metrics_by_hand():
    pc1 = np.array([[0.0, 0.0, 10.0]] * 4)
    gt = np.array([[1.0, 0, 0], [1.0, 0, 0], [0.0, 0, 1.0], [0.0, 2.0, 0]])
    err = np.array([[0.04, 0, 0], [0.0, 0.08, 0], [0.2, 0, 0], [0, 0, 0.5]])
    m = scene_flow_metrics(pc1, gt + err, gt)
    e = np.array([0.04, 0.08, 0.2, 0.5])
    r = e / np.array([1, 1, 1, 2.0])
    assert m["EPE3D"] == pytest.approx(e.mean())
    assert m["Acc3DS"] == pytest.approx(0.25)   # only point 0 (e < 0.05)
    assert m["Acc3DR"] == pytest.approx(0.5)    # points 0, 1
    assert m["Outliers3D"] == pytest.approx(0.5)  # point 2 (r = 0.2 > 0.1) and 3 (e > 0.3)
    assert ((e < 0.05) | (r < 0.05)).mean() == m["Acc3DS"]
    # 2D: point 0 moves 105 px in u, error 4.2 px; relative 0.04 < 0.05 -> accurate.
    def px(p):
        return project(pc1[:1] + p[None])[0]
    e2_0 = np.linalg.norm(px(gt[0] + err[0]) - px(gt[0]))
    assert e2_0 == pytest.approx(0.04 * 1050 / 10)
    e2 = [np.linalg.norm(project(pc1[i:i + 1] + gt[i] + err[i]) - project(pc1[i:i + 1] + gt[i])) for i in range(4)]
    assert m["EPE2D"] == pytest.approx(np.mean(e2))
    # Acc2D: point 0 (4.2 px) and point 3 (10 px of a 210 px flow, r2 = 0.048).
    assert m["Acc2D"] == pytest.approx(0.5)


def test_perfect_prediction():
    rng = np.random.default_rng(0)
    pc1 = rng.uniform([-5, -1, 5], [5, 1, 30], (50, 3))
    gt = rng.normal(0, 0.5, (50, 3))
    m = scene_flow_metrics(pc1, gt, gt)
    assert m["EPE3D"] == 0 and m["EPE2D"] == 0
    assert m["Acc3DS"] == 1 and m["Acc3DR"] == 1 and m["Acc2D"] == 1 and m["Outliers3D"] == 0


def test_2d_metrics_count_only_points_in_the_image():
    # Beside the sensor (z = 0.01 m, 10 m to the side), behind it, below the image:
    # none has a 2-D error; the point on the optical axis has 0.02 m * 105 px/m.
    pc1 = np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 0.01], [0.0, 0.0, -5.0], [0.0, 10.0, 10.0]])
    gt = np.array([[1.0, 0.0, 0.0]] * 4)
    m = scene_flow_metrics(pc1, gt + [0.02, 0.0, 0.0], gt)
    assert m["EPE2D"] == pytest.approx(2.1)
    assert m["Acc2D"] == 1.0
    assert m["EPE3D"] == pytest.approx(0.02)  # the 3-D metrics count every point
    assert np.isnan(scene_flow_metrics(pc1[1:], gt[1:], gt[1:])["EPE2D"])
