"""The package's layers: each module imports only its own layer and the layers below it, and
``import dfswarm`` loads none of the heavy dependencies."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "dfswarm"
# lower layers first; a module may import from its own layer or any layer left of it
LAYERS = ["core", "sim", "mission", "output", "paper", "apps"]
RANK = {"core": 0, "sim": 1, "mission": 2, "output": 2, "paper": 3, "apps": 4, "envs": 4}
# the one declared upward reach: Result's convenience methods call the output layer
ALLOWED = {("sim/result.py", "output")}


def _imports(path: Path) -> list[str]:
    """Absolute dotted names (within dfswarm) of every import in a module, however nested."""
    rel = path.relative_to(PKG).with_suffix("").parts
    pkg = list(rel[:-1])
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if node.module and node.module.startswith("dfswarm."):
                    out.append(node.module.removeprefix("dfswarm."))
                continue
            base = pkg[: len(pkg) - (node.level - 1)]
            mod = [*base, *(node.module.split(".") if node.module else [])]
            out.append(".".join(mod) if mod else "")
        elif isinstance(node, ast.Import):
            out += [a.name.removeprefix("dfswarm.") for a in node.names
                    if a.name.startswith("dfswarm.")]  # fmt: skip
    return out


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] in RANK:
            yield path, rel


@pytest.mark.parametrize("path,rel", list(_modules()), ids=lambda x: str(x))
def test_no_upward_import(path, rel):
    layer = rel.parts[0]
    for target in _imports(path):
        top = target.split(".")[0]
        if top not in RANK or top == layer:
            continue
        if (rel.as_posix(), top) in ALLOWED:
            continue
        assert RANK[top] < RANK[layer], f"{rel} ({layer}) imports {target} ({top})"
        assert not (RANK[top] == RANK[layer]), f"{rel}: sibling layers import each other"


def test_every_module_is_in_a_layer():
    loose = [p.name for p in PKG.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
    assert loose == []


def test_import_loads_no_heavy_dependency():
    code = (
        "import sys, dfswarm\n"
        "heavy = ['numba', 'scipy', 'pydantic', 'matplotlib', 'xarray', 'click', 'PIL',\n"
        "         'gymnasium', 'pettingzoo']\n"
        "print(','.join(m for m in heavy if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_names_resolve():
    import dfswarm

    for name in dfswarm.__all__:
        assert getattr(dfswarm, name) is not None, name
