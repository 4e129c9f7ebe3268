"""The sweep file's keys as pydantic models: their JSON Schema and their reference page.

:func:`dfswarm.apps.sweep_spec.load_sweep` reads and checks sweep files (and validates every
run with the scenario loader); these models describe the same keys for editors
(``dfswarm schema --sweep``) and for ``docs/reference/sweep.md``. The key names, the modes and
the metrics are taken from the loader's own constants, and the tests check that the loader and
this schema refuse the same wrong keys and types.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..output.metrics import METRICS
from .sweep_spec import MODES


class _Table(BaseModel):
    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, use_attribute_docstrings=True
    )


class RangeValue(_Table):
    """``{range = N}``: the integers 0, 1, ..., N − 1 (or ``[start, stop]``: start to stop − 1)."""

    range: Annotated[int, Field(ge=1)] | Annotated[list[int], Field(min_length=2, max_length=2)]
    """N ≥ 1, or [start, stop] with start < stop."""


class RandomValue(_Table):
    """``{random = N}``: N points drawn uniformly in the base scenario's domain, per run."""

    random: (
        Annotated[int, Field(ge=1)]
        | Annotated[list[Annotated[int, Field(ge=1)]], Field(min_length=1)]
    )
    """The number of points, or a list of numbers (one run each)."""
    seed: Annotated[int, Field(ge=0)] | None = None
    """The draw's seed (omitted: the run's seed parameter)."""


class PlotSpec(_Table):
    """``[plot]``: which metric sweep.png draws against which parameter."""

    metric: Literal[METRICS] = "final_cost"  # type: ignore[valid-type]
    """A column of the comparison table."""
    x: str | None = None
    """The parameter on the x axis, a dotted key of [parameters] (default: the first that is
    not seed)."""


Value = list[Any] | RangeValue | RandomValue | Any


class SweepSpec(_Table):
    """A sweep file: a base scenario, the parameters to vary by dotted key, and a plot."""

    base: Annotated[str, Field(min_length=1)]
    """The base scenario: a bundled name or a TOML file (relative to the sweep file)."""
    mode: Literal[MODES] = "grid"  # type: ignore[valid-type]
    """grid: every combination of the values; list: row by row (lists of one length)."""
    duration: Annotated[float, Field(ge=0)] | None = None
    """Every run's duration (omitted: the base scenario's) [s]."""
    parameters: Annotated[dict[str, Value], Field(min_length=1)]
    """Dotted keys into the base scenario (`controller.beta`, `"agents[0].positions"`) → a list
    of values, `{range = ...}`, `{random = ...}` or one fixed value; `seed` seeds the random
    starts and random losses."""
    plot: PlotSpec | None = None
    """What sweep.png shows."""


def sweep_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a sweep file, as ``dfswarm schema --sweep`` writes it."""
    from ..mission.schema import tidy_schema

    return tidy_schema(
        SweepSpec.model_json_schema(),
        "dfswarm sweep file",
        "A dfswarm parameter sweep (dfswarm sweep; the reference: docs/reference/sweep.md). "
        "Every run is validated against the scenario schema before anything runs.",
    )


__all__ = ["SweepSpec", "sweep_json_schema"]
