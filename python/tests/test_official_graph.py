"""THE key test: the authors' own graph (fixtures/official-graph-ft3d) reproduced."""
import numpy as np
import pytest

from halflow_ref import convert_tfnames, forward

FPS_NAMES = {
    "fps_idx.sa1.layer1": "fps.pc1.l1",
    "fps_idx.sa1.layer2": "fps.pc1.l2",
    "fps_idx.sa1.layer1.pc2": "fps.pc2.l1",
    "fps_idx.sa1.layer2.pc2": "fps.pc2.l2",
    "fps_idx.sa1.layer3.pc2": "fps.pc2.l3",
    "fps_idx.layer3_flow": "fps.l3_flow",
    "fps_idx.layer4": "fps.l4",
}


@pytest.fixture(scope="module")
def run(fixtures):
    d = fixtures / "official-graph-ft3d"
    w = convert_tfnames(d / "weights-tfnames.safetensors")
    r = forward(np.load(d / "pc1.npy"), np.load(d / "pc2.npy"), w, "ft3d", intermediates=True)
    return r, np.load(d / "expected.npz")


def test_centre_and_fps_lists_identical(run):
    r, e = run
    assert np.array_equal(r["center"], e["center"])  # float32 centring, bit-exact
    np.testing.assert_array_equal(r["xyz.pc1.l0"], e["xyz1_l0"])
    for theirs, ours in FPS_NAMES.items():
        assert np.array_equal(e[theirs], r[ours]), theirs
    # PC1's encoder layer3 (unused by the graph) samples the same points as layer3_flow.
    assert np.array_equal(e["fps_idx.sa1.layer3"], r["fps.l3_flow"])
    np.testing.assert_allclose(r["xyz.pc1.l1"], e["fps_xyz.sa1.layer1"], atol=1e-6)
    np.testing.assert_allclose(r["xyz.pc1.l4"], e["fps_xyz.layer4"], atol=1e-6)


@pytest.mark.parametrize("level", ["flow_l0", "flow_l1", "flow_l2", "flow_l3"])
def test_flows_match(run, level):
    r, e = run
    err = np.abs(r[level] - e[level])
    assert err.max() < 1e-4, err.max()  # measured: max 1.09e-6 (flow_l3)
    assert err.max() < 5e-6  # float32 round-off of the original; a wrong reading is far above
