"""PLACEHOLDER — being written (TOML schema, validation, ScenarioError, load_scenario)."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario file that cannot be used: one line naming the file, the key and the problem."""


def load_scenario(source):  # pragma: no cover - placeholder
    raise NotImplementedError


def scenario_from_dict(data, source="<dict>"):  # pragma: no cover - placeholder
    raise NotImplementedError


def bundled_scenarios():  # pragma: no cover - placeholder
    return []
