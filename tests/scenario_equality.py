"""Field-by-field equality of two scenarios (arrays exactly), for the round-trip tests."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from dfswarm.core.footprints import Footprint
from dfswarm.sim.scenario import AgentGroup, Scenario

SKIP = {"source"}  # where a scenario or raster came from: the file, not the mission


def differences(a, b, path: str = "scenario", task0: str = "task") -> list[str]:
    """Every place where ``a`` and ``b`` differ (empty when equal)."""
    if isinstance(a, Scenario) and isinstance(b, Scenario):
        task0 = a.tasks[0].name
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return [f"{path}: {type(a).__name__} != {type(b).__name__}"]
        out = []
        for f in dataclasses.fields(a):
            if f.name in SKIP:
                continue
            x, y = getattr(a, f.name), getattr(b, f.name)
            if isinstance(a, AgentGroup) and f.name == "footprints":
                x, y = a.task_footprints(task0), b.task_footprints(task0)
            out += differences(x, y, f"{path}.{f.name}", task0)
        return out
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
            return [f"{path}: arrays differ ({x.shape} vs {y.shape})"]
        return []
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        if list(a) != list(b):
            return [f"{path}: keys {list(a)} != {list(b)}"]
        return [d for k in a for d in differences(a[k], b[k], f"{path}[{k!r}]", task0)]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in
                differences(x, y, f"{path}[{i}]", task0)]  # fmt: skip
    if isinstance(a, Footprint) != isinstance(b, Footprint):
        return [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]
