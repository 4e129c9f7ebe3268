"""Every name of the public API has a docstring: what the API reference of the docs shows.

ruff's D101-D103 (pyproject: restricted to the public modules) catch a missing docstring in
those files; this test walks `dfswarm.__all__` itself, so that a name exported from another
module, or a method whose docstring is only inherited from nowhere, is caught too.
"""

from __future__ import annotations

import functools
import inspect

import pytest

import dfswarm

NAMES = [n for n in dfswarm.__all__ if n != "__version__"]


def _doc(cls: type, name: str) -> str | None:
    """The docstring of ``cls.name``, its own or the first one up the MRO (as the docs show)."""
    for klass in cls.__mro__:
        member = vars(klass).get(name)
        if member is None:
            continue
        target = member.fget if isinstance(member, property) else member
        target = getattr(target, "func", target)  # functools.cached_property
        target = getattr(target, "__func__", target)
        doc = getattr(target, "__doc__", None)
        if doc and doc.strip():
            return doc
    return None


def test_every_exported_name_is_in_the_api_reference_page():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "reference" / "api.md").read_text()
    missing = [n for n in NAMES if f".{n}\n" not in page]
    assert not missing, f"not in docs/reference/api.md: {missing}"


@pytest.mark.parametrize("name", NAMES)
def test_exported_name_has_a_docstring(name):
    obj = getattr(dfswarm, name)
    assert (obj.__doc__ or "").strip(), f"dfswarm.{name} has no docstring"
    if inspect.isclass(obj) and obj.__doc__.startswith(f"{name}("):
        pytest.fail(f"dfswarm.{name}: only the dataclass's generated signature")
    if not inspect.isclass(obj):
        return
    bare = []
    for key, member in vars(obj).items():
        if key.startswith("_"):
            continue
        kinds = (property, staticmethod, classmethod, functools.cached_property)
        if isinstance(member, kinds) or inspect.isfunction(member):
            if _doc(obj, key) is None:
                bare.append(key)
    assert not bare, f"dfswarm.{name}: public members without a docstring: {bare}"
