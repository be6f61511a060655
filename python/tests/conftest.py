import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "python" / "scripts"))  # make_golden helpers


def fixtures_dir():
    """The shared fixtures: $HALFLOW_FIXTURES, else ../shared/fixtures beside the repo."""
    env = os.environ.get("HALFLOW_FIXTURES")
    cands = [Path(env)] if env else []
    cands += [REPO.parent / "shared" / "fixtures", REPO.parents[1] / "shared" / "fixtures",
              Path("/work/shared/fixtures")]
    for c in cands:
        if (c / "official-graph-ft3d").is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def fixtures():
    d = fixtures_dir()
    if d is None:
        pytest.skip("shared fixtures not found (set HALFLOW_FIXTURES)")
    return d
