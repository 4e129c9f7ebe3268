"""The README stays true: every Python block in it runs as written, and its speed table is the
one the benchmark measured."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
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


def test_the_speed_table_is_the_one_dfswarm_bench_measured():
    """The README's speed table is made from docs/bench.json (scripts/speed_table.py), not typed."""
    from dfswarm.apps.bench_table import replace_in, speed_table

    res = json.loads((ROOT / "docs" / "bench.json").read_text(encoding="utf-8"))
    table = speed_table(res)
    for page in ("README.md", "docs/speed.md"):
        text = (ROOT / page).read_text(encoding="utf-8")
        assert table in text, f"{page}: stale speed table (scripts/speed_table.py --write {page})"
    assert res["machine"]["cpu"] in table  # the processor is named
    with pytest.raises(ValueError, match="markers"):
        replace_in("no table here", table)
