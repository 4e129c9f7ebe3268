"""The mission file's schema of plug-in tables, derived from the registries: the keys of a
``[footprints.NAME]`` table are its shape's parameters, those of ``[agents.vehicle]`` its
model's, those of ``[controller]`` every registered law's gains. Each parameter is declared
once (:mod:`dfswarm.core.params`); here it becomes a strict pydantic field, so that a bad value
gets the same one-line message as any other key of the file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from ..core.params import Param, params_of
from .spec import Invalid, Loc, _problem, params_model


def validate_params(
    params: Sequence[Param], table: Mapping[str, Any], loc: Loc, what: str
) -> dict[str, Any]:
    """The keys ``table`` gives, checked against ``params`` (Invalid at ``loc`` + key on the
    first problem: an unknown key, a bad value, a missing required key); ``what`` names the
    table's kind in messages (``"a 'disk' footprint"``)."""
    names = [p.name for p in params]
    for key in table:
        if key not in names:
            import difflib

            close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.75)
            why = (
                f"unknown key {key!r} (did you mean {close[0]!r}?)"
                if close
                else f"unknown key for {what} (keys: {', '.join(names)})"
            )
            raise Invalid((*loc, key), why)
    try:
        params_model(what, tuple(params)).model_validate(dict(table))
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        raise Invalid((*loc, *err["loc"]), _problem(err)) from None
    return {k: v for k, v in table.items() if v is not None}


def require(params: Sequence[Param], given: Mapping[str, Any], loc: Loc, what: str) -> None:
    """Invalid ``missing required key (for WHAT)`` for the first required parameter absent."""
    for p in params:
        if p.required and given.get(p.name) is None:
            raise Invalid((*loc, p.name), f"missing required key (for {what})")


def plugin_keys() -> set[str]:
    """Every key a plug-in table may hold (for "did you mean" suggestions)."""
    from ..core.footprints import FOOTPRINTS
    from ..sim.dynamics import VEHICLES
    from ..sim.laws import gain_params

    keys = set(gain_params())
    for _, shape in FOOTPRINTS.items():
        keys.update(p.name for p in shape.params)
    for _, cls in VEHICLES.items():
        keys.update(p.name for p in params_of(cls))
    return keys
