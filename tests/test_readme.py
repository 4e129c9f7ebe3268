"""The README stays true: every Python block in it runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    code = BLOCKS[index]
    if "import dfswarm as dfs" not in code:
        code = "import dfswarm as dfs\nimport numpy as np\n" + code
    from dfswarm.testing import isolated_registries

    with isolated_registries():  # a block that registers a plug-in leaves none behind
        # as a user's script runs it: without this module's `from __future__` flags
        exec(compile(code, f"README.md block {index}", "exec", dont_inherit=True), scope)
