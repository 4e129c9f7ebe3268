"""The documentation's examples run, and the outputs it shows are the ones printed.

* Every ```` ```python ```` block of a page under docs/ runs, the blocks of one page in order
  in one namespace, in an empty directory (the README's blocks: tests/test_readme.py). A block
  that cannot run in the tests is fenced ```` ```{.python .no-run} ```` instead.
* A ```` ```console ```` block right after a `<!-- checked -->` line, in the README or the docs,
  is run command by command (`$ ` lines, in bash, in one empty directory) and each command's
  output must be the lines shown under it; `...` stands for any text within a line, a line of
  only `...` for any number of lines (wall times, costs that differ in the last digits).
* A ```` ```toml ```` block after `<!-- checked -->` is a whole mission: it must validate.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "reference" not in p.relative_to(DOCS).parts[:1])
FENCE = re.compile(r"^```(\S*)\n(.*?)^```$", re.M | re.S)
CHECKED = re.compile(r"^<!-- checked -->\n```(console|toml)\n(.*?)^```$", re.M | re.S)


def _python_blocks(page: Path) -> list[str]:
    return [body for lang, body in FENCE.findall(page.read_text(encoding="utf-8"))
            if lang == "python"]  # fmt: skip


def _checked(kind: str) -> list:
    out = []
    for page in [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]:
        text = page.read_text(encoding="utf-8")
        for i, m in enumerate(CHECKED.finditer(text)):
            if m.group(1) == kind:
                where = str(page.relative_to(ROOT))
                out.append(pytest.param(where, i, m.group(2), id=f"{where}-{i}"))
    return out


RUNNABLE = [p for p in PAGES if _python_blocks(p)]


def test_the_docs_have_runnable_and_checked_examples():
    assert len(RUNNABLE) >= 8
    assert len(_checked("console")) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("page", RUNNABLE, ids=lambda p: str(p.relative_to(DOCS)))
def test_python_blocks_of_a_page_run(page, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    scope: dict = {"__name__": "__docs__"}
    from dfswarm.testing import isolated_registries

    with isolated_registries():  # a page that registers a plug-in leaves none behind
        for i, code in enumerate(_python_blocks(page)):
            where = f"{page.relative_to(ROOT)} block {i}"
            # as a user's script runs it: without this module's `from __future__` flags
            exec(compile(code, where, "exec", dont_inherit=True), scope)
    import matplotlib.pyplot as plt

    plt.close("all")


def _expected_pattern(lines: list[str]) -> re.Pattern[str]:
    parts = []
    for line in lines:
        if line.strip() == "...":
            parts.append(r"(?:[^\n]*\n)*?")
        else:
            parts.append(".*?".join(map(re.escape, line.split("..."))) + r"\n")
    return re.compile("".join(parts))


def _commands(block: str) -> list[tuple[str, list[str]]]:
    out: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        if line.startswith("$ "):
            out.append((line[2:], []))
        else:
            assert out, f"output before any command: {line!r}"
            out[-1][1].append(line)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("where,index,block", _checked("console"))
def test_console_block_prints_what_it_shows(where, index, block, tmp_path):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "COLUMNS": "100", "NO_COLOR": "1"}  # fmt: skip
    for command, expected in _commands(block):
        res = subprocess.run(["bash", "-c", command + " 2>&1"], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=300)  # fmt: skip
        got = res.stdout
        pattern = _expected_pattern(expected)
        assert pattern.fullmatch(got), (
            f"{where}, block {index}: `{command}` printed\n{got}\ninstead of\n"
            + "\n".join(expected)
        )


@pytest.mark.parametrize("where,index,block", _checked("toml"))
def test_checked_toml_block_is_a_valid_mission(where, index, block):
    from dfswarm.mission.load import scenario_from_dict

    sc = scenario_from_dict(tomllib.loads(block), source=f"{where} block {index}")
    assert sc.n_agents >= 1
