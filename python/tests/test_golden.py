"""tests/golden/*.safetensors are what the code in this package produces."""
import numpy as np
import pytest

from conftest import REPO
from halflow_ref import forward, prepare, read_safetensors
from halflow_ref.random_weights import random_weights

GOLDEN = REPO / "tests" / "golden"


@pytest.fixture(scope="module")
def weights():
    return random_weights(1)


@pytest.mark.parametrize("case", ["ft3d", "small"])
def test_golden_reproduced(case, weights):
    t, meta = read_safetensors(GOLDEN / f"{case}.safetensors")
    assert meta["weights_seed"] == "1"
    preset = meta["preset"] if meta["preset"] in ("ft3d", "kitti") else int(meta["n"])
    r = forward(t["pc1"], t["pc2"], weights, preset, intermediates=True)
    for name, a in t.items():
        if name.startswith("sample."):
            continue
        if a.dtype == np.int32:
            assert np.array_equal(a, r[name]), name
        else:
            ref = np.asarray(r[name], np.float64)
            np.testing.assert_allclose(a, ref, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(ref).max()), err_msg=name)


@pytest.mark.parametrize("case", ["ft3d", "small"])
def test_golden_inputs_from_prepare(case, fixtures):
    from make_golden import load_velodyne_as_net  # python/scripts
    t, meta = read_safetensors(GOLDEN / f"{case}.safetensors")
    c1 = load_velodyne_as_net(fixtures / "kitti-odometry-00" / "000000.bin")
    c2 = load_velodyne_as_net(fixtures / "kitti-odometry-00" / "000001.bin")
    assert meta["filtered_points"] == f"{len(c1)},{len(c2)}"
    pc1, pc2, i1, i2 = prepare(c1, c2, int(meta["n"]), int(meta["sample_seed"]))
    assert np.array_equal(i1, t["sample.idx1"]) and np.array_equal(i2, t["sample.idx2"])
    assert np.array_equal(pc1, t["pc1"]) and np.array_equal(pc2, t["pc2"])
