"""The README's Python example runs as written (from the repository root) and gives the CLI's array."""

import os
import re

import numpy as np
from conftest import REPO


def test_the_readme_python_example_runs(cli_kitti_flow):
    text = (REPO / "README.md").read_text()
    section = text[text.index("\n## Python\n"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) == 5
    here = os.getcwd()
    os.chdir(REPO)
    try:
        scope = {}
        exec(compile(code, "README.md", "exec"), scope)
    finally:
        os.chdir(here)
    flow = scope["flow"]
    assert np.array_equal(flow, cli_kitti_flow, equal_nan=True)
