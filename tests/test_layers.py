"""The package's layers: each module imports only its own layer and the layers below it, no two
modules import each other (directly or round a loop), and ``import dfswarm`` loads none of the
heavy dependencies.

Imports inside functions count (they are imports all the same); those under
``if TYPE_CHECKING:`` do not (they never run)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "dfswarm"
# a module may import from its own layer or any layer of lower rank; equal ranks are siblings
# and may not import each other
RANK = {"core": 0, "sim": 1, "mission": 2, "output": 2, "paper": 3, "testing": 3, "apps": 4,
        "envs": 4}  # fmt: skip
# The one declared upward reach: Result.save(), .plot() and .summary() call the output layer's
# writers (imported inside those methods), so that a user's ``res.save(...)`` keeps working.
ALLOWED = {("sim/result.py", "output")}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(sub) for sub in ast.walk(node))
    return skip


def _imports(path: Path, *, typing_too: bool = True) -> list[str]:
    """Dotted names (within dfswarm, without the prefix) of every import in a module, however
    nested; ``typing_too=False`` leaves out those under ``if TYPE_CHECKING:``."""
    rel = path.relative_to(PKG).with_suffix("").parts
    pkg = list(rel[:-1])  # the package a relative import starts from (an __init__ too)
    tree = ast.parse(path.read_text())
    skip = set() if typing_too else _type_checking_nodes(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if node.module and node.module.startswith("dfswarm."):
                    base = node.module.removeprefix("dfswarm.")
                    out += [base] + [f"{base}.{a.name}" for a in node.names]
                continue
            up = pkg[: len(pkg) - (node.level - 1)]
            mod = ".".join([*up, *(node.module.split(".") if node.module else [])])
            out += [mod] if mod else []
            out += [f"{mod}.{a.name}" if mod else a.name for a in node.names]
        elif isinstance(node, ast.Import):
            out += [a.name.removeprefix("dfswarm.") for a in node.names
                    if a.name.startswith("dfswarm.")]  # fmt: skip
    return out


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] in RANK:
            yield path, rel


def _name(rel: Path) -> str:
    parts = rel.with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@pytest.mark.parametrize("path,rel", list(_modules()), ids=lambda x: str(x))
def test_no_upward_or_sibling_import(path, rel):
    layer = rel.parts[0]
    for target in _imports(path):
        top = target.split(".")[0]
        if top not in RANK or top == layer:
            continue
        if (rel.as_posix(), top) in ALLOWED:
            continue
        assert RANK[top] != RANK[layer], f"{rel} ({layer}) imports its sibling {target} ({top})"
        assert RANK[top] < RANK[layer], f"{rel} ({layer}) imports {target} ({top}), a layer above"


def _graph() -> dict[str, set[str]]:
    """Module → the package's modules it imports at run time."""
    mods = {_name(rel): path for path, rel in _modules()}
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for target in _imports(path, typing_too=False):
            while target and target not in mods:  # `from .x import name`: the module x
                target = target.rpartition(".")[0]
            if target and target != m:
                edges[m].add(target)
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycles():
    found = _cycles(_graph())
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_cycle_check_sees_a_cycle():
    """The check above can fail: a loop through three modules, and one through a function-level
    import, are found; an import under TYPE_CHECKING is not an edge."""
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(edges) == [["a", "b", "c"]]
    assert _cycles({"x": {"y"}, "y": set()}) == []
    tree = ast.parse("if TYPE_CHECKING:\n    import os\ndef f():\n    import sys\n")
    skipped = _type_checking_nodes(tree)
    kept = [n for n in ast.walk(tree) if isinstance(n, ast.Import) and id(n) not in skipped]
    assert [a.name for n in kept for a in n.names] == ["sys"]


def test_every_module_is_in_a_layer():
    loose = [p.name for p in PKG.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
    folders = [p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()]
    assert loose == []
    assert sorted(set(folders) - set(RANK)) == []


def test_import_loads_no_heavy_dependency():
    code = (
        "import sys, dfswarm\n"
        "heavy = ['numpy', 'numba', 'scipy', 'pydantic', 'matplotlib', 'xarray', 'click',\n"
        "         'PIL', 'gymnasium', 'pettingzoo']\n"
        "print(','.join(m for m in heavy if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_names_resolve():
    import dfswarm

    for name in dfswarm.__all__:
        assert getattr(dfswarm, name) is not None, name
