"""halflow.convert writes the CLI's bytes, and the converted weights reproduce the authors' own graph."""

import json

import numpy as np
import pytest
from conftest import REPO

import halflow


def fixture(rel):
    """A file of the shared fixtures (`../shared/fixtures` beside the checkout, or beside the worktrees)."""
    for base in (REPO.parent / "shared" / "fixtures", REPO.parent.parent / "shared" / "fixtures"):
        if (base / rel).exists():
            return base / rel
    pytest.fail(f"shared fixture {rel} not found beside {REPO}")


def safetensors_parts(path):
    """(header as a dict, tensor data bytes) of a .safetensors file."""
    data = path.read_bytes()
    n = int.from_bytes(data[:8], "little")
    return json.loads(data[8 : 8 + n]), data[8 + n :]


def test_convert_equals_the_cli_and_runs_the_official_graph_case(cli, tmp_path):
    case = fixture("official-graph-ft3d")
    tf_named = case / "weights-tfnames.safetensors"
    out = tmp_path / "w.safetensors"
    halflow.convert(tf_named, out, meta={"preset": "ft3d"})
    cli("convert", tf_named, "-o", tmp_path / "cli.safetensors", "--meta", "preset=ft3d")
    # Same header (the metadata's key order varies from run to run, the CLI's too) and the same tensor bytes.
    assert safetensors_parts(out) == safetensors_parts(tmp_path / "cli.safetensors")
    # The released graph is fed the clouds as given (the first 2048 points are the layer-0 centres).
    r = halflow.Engine(out).flow(np.load(case / "pc1.npy"), np.load(case / "pc2.npy"), as_given=True, all_levels=True)
    expected = np.load(case / "expected.npz")
    assert np.array_equal(r.rows, np.arange(2048))
    np.testing.assert_allclose(r.center, expected["center"], atol=1e-5)
    np.testing.assert_allclose(r.flow, expected["flow_l0"], atol=1e-4)
    for (_, flow), name in zip(r.levels, ("flow_l1", "flow_l2", "flow_l3")):
        np.testing.assert_allclose(flow, expected[name], atol=1e-4)
