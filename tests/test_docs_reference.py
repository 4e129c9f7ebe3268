"""The generated file reference: every key described, every key documented, the pages current."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dfswarm.apps.reference import reference_pages
from dfswarm.apps.sweep_schema import SweepSpec
from dfswarm.mission import spec
from dfswarm.mission.reference import UNITS, split_unit, toml_block

ROOT = Path(__file__).resolve().parents[1]


def _models(root: type) -> list[type]:
    """Every pydantic model reachable from ``root`` through its fields' annotations."""
    from pydantic import BaseModel

    seen: list[type] = []
    todo = [root]
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.append(model)
        for field in model.model_fields.values():
            stack = [field.annotation]
            while stack:
                t = stack.pop()
                if isinstance(t, type) and issubclass(t, BaseModel):
                    todo.append(t)
                stack += list(getattr(t, "__args__", ()))
    return seen


MODELS = _models(spec.ScenarioSpec) + _models(SweepSpec)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.__name__)
def test_every_key_has_a_one_line_description(model):
    assert model.__doc__, f"{model.__name__} has no docstring"
    for key, field in model.model_fields.items():
        text = " ".join((field.description or "").split())
        assert text, f"{model.__name__}.{key} has no description (add a docstring under it)"
        assert text.endswith((".", ")")), f"{model.__name__}.{key}: not a sentence: {text!r}"
        assert len(text) < 240, f"{model.__name__}.{key}: more than one line: {text!r}"
        m = re.search(r"\[([^\[\]]+)\]\.?$", text)
        if m and m.group(1)[0].isalpha() and "," not in m.group(1):
            assert m.group(1) in UNITS, f"{model.__name__}.{key}: unknown unit [{m.group(1)}]"


def test_units_come_out_of_the_description():
    assert split_unit("Time step [s].") == ("Time step.", "s")
    assert split_unit("The rectangle: [[xmin, xmax], [ymin, ymax]] [length].")[1] == "length"
    assert split_unit("A point [x, y].") == ("A point [x, y].", "")  # not a unit


def test_committed_reference_pages_are_up_to_date():
    stale = [
        str(rel)
        for rel, text in reference_pages(ROOT).items()
        if not (ROOT / rel).exists() or (ROOT / rel).read_text(encoding="utf-8") != text
    ]
    assert not stale, f"out of date: {stale}; run `python scripts/make_reference.py`"


def test_the_mission_reference_documents_every_key_the_schema_accepts():
    page = (ROOT / "docs" / "reference" / "mission.md").read_text(encoding="utf-8")
    sections = re.split(r"^## ", page, flags=re.M)
    keys = {
        key
        for section in sections
        for key in re.findall(r"^\| `([A-Za-z_]+)` \|", section, flags=re.M)
    }
    for model in _models(spec.ScenarioSpec):
        missing = set(model.model_fields) - keys
        assert not missing, f"{model.__name__}: {missing} not in docs/reference/mission.md"
    # and each table's own section lists exactly its keys
    domain = next(s for s in sections if s.startswith("`[domain]`"))
    assert re.findall(r"^\| `(\w+)` \|", domain, flags=re.M) == list(spec.DomainSpec.model_fields)


def test_examples_are_cut_verbatim_from_the_files():
    text = "# about the file\nname = 'x'\n\n[domain]  # here\nspacing = 1\n\n[[agents]]\na = 1\n"
    assert toml_block(text, "top level") == "name = 'x'"
    assert toml_block(text, "[domain]") == "[domain]  # here\nspacing = 1"
    assert toml_block(text, "[[agents]]") == "[[agents]]\na = 1"
    assert toml_block(text, "[safety]") is None
