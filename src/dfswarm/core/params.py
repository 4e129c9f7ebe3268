"""Declared parameters of plug-ins: one definition of each parameter of a footprint, a law or
a vehicle — its type, default and bounds — read by the Python constructor's check
(:func:`check_params`) and by the mission file's schema (:mod:`dfswarm.mission.plugins` builds
its pydantic model from the same declaration).

A plug-in is a frozen dataclass; each field of type ``float``, ``int``, ``bool`` or ``str``
(or one of these ``| None``) is a parameter. :func:`param` adds what the type cannot say::

    @dataclass(frozen=True)
    class GradientLaw:
        alpha: float = param(1.0, gt=0)
        alpha_heading: float | None = param(None, ge=0)

        def __post_init__(self) -> None:
            check_params(self)       # "alpha must be > 0 (got -1.0)"

Fields of other types (arrays, nested laws) are not parameters.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from collections.abc import Sequence
from dataclasses import MISSING, dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .limits import Bound

KINDS = (float, int, bool, str)
_META = "dfswarm.param"


class _Required:
    """The default of a parameter that has none (the constructor needs it)."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Bounds:
    """What :func:`param` records beside the type: bounds, choices, file requirement, doc."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None
    required: bool = False  # a mission file must give it, even though Python has a default
    doc: str = ""
    why: str = ""  # the reason for ``le`` (a :class:`dfswarm.core.limits.Bound`'s)


@dataclass(frozen=True)
class Param:
    """One parameter of a plug-in, as the schema and the checks see it."""

    name: str
    kind: type  # float, int, bool or str
    default: Any = REQUIRED  # REQUIRED: the constructor needs it
    optional: bool = False  # None is allowed (and means "not set")
    bounds: Bounds = Bounds()

    @property
    def required(self) -> bool:
        """Whether a mission file must give it."""
        return self.default is REQUIRED or self.bounds.required


def param(
    default: Any = MISSING,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: Sequence[str] | None = None,
    required: bool = False,
    doc: str = "",
    limit: Bound | None = None,
) -> Any:
    """A dataclass field declared as a parameter (``default`` omitted: a required one).
    ``limit``: a :class:`dfswarm.core.limits.Bound` (its ``le`` and the reason for it)."""
    why = ""
    if limit is not None:
        le, why = limit.le if le is None else min(le, limit.le), limit.why
    b = Bounds(gt, ge, lt, le, tuple(choices) if choices is not None else None, required, doc,
               why)  # fmt: skip
    return dataclasses.field(default=default, metadata={_META: b})


_PARAMS: dict[type, tuple[Param, ...]] = {}


def params_of(cls: type) -> tuple[Param, ...]:
    """The parameters of a dataclass, in field order (see the module's text); read once per
    class."""
    if cls not in _PARAMS:
        _PARAMS[cls] = _read_params(cls)
    return _PARAMS[cls]


def field_hint(cls: type, f: dataclasses.Field) -> Any:
    """A dataclass field's type, resolved (``from __future__ import annotations`` leaves a
    string): in the class's module, else the plain names float, int, bool, str (``| None``);
    None when it cannot be resolved."""
    hint = f.type
    if not isinstance(hint, str):
        return hint
    module = sys.modules.get(cls.__module__)
    try:
        return eval(hint, dict(vars(module)) if module else {}, dict(vars(cls)))
    except Exception:
        parts = {p.strip() for p in hint.split("|")}
        base = parts - {"None"}
        names = {"float": float, "int": int, "bool": bool, "str": str}
        if len(base) == 1 and next(iter(base)) in names:
            kind = names[next(iter(base))]
            return kind | None if "None" in parts else kind
        return None


def _read_params(cls: type) -> tuple[Param, ...]:
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__name__} is not a dataclass: its parameters cannot be read")
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        kind, optional = _kind(field_hint(cls, f))
        if kind is None:
            continue
        default = f.default
        if default is MISSING:
            default = REQUIRED if f.default_factory is MISSING else f.default_factory()
        out.append(Param(f.name, kind, default, optional, f.metadata.get(_META, Bounds())))
    return tuple(out)


def _kind(hint: Any) -> tuple[type | None, bool]:
    """(float/int/bool/str, whether None is allowed) of a field's type, or (None, False)."""
    if hint in KINDS:
        return hint, False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and args[0] in KINDS and len(typing.get_args(hint)) == 2:
            return args[0], True
    return None, False


def problem(p: Param, value: Any) -> str | None:
    """Why ``value`` is not acceptable for ``p`` (a phrase), or None."""
    if value is None:
        return None if p.optional else "is missing"
    b = p.bounds
    if p.kind is bool:
        return None if isinstance(value, bool) else f"expected true or false (got {value!r})"
    if p.kind is str:
        if not isinstance(value, str):
            return f"expected a string (got {value!r})"
        if b.choices is not None and value not in b.choices:
            return f"must be one of {', '.join(map(repr, b.choices))} (got {value!r})"
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:  # NumPy scalars and the like
            value = float(value) if p.kind is float else value
        except (TypeError, ValueError):
            pass
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"expected a number (got {value!r})"
    v = float(value)
    if p.kind is int and not (isinstance(value, int) or v.is_integer()):
        return f"must be an integer{_range(b)} (got {value!r})"
    for bound, op, ok in (
        (b.gt, ">", lambda x, y: x > y),
        (b.ge, ">=", lambda x, y: x >= y),
        (b.lt, "<", lambda x, y: x < y),
        (b.le, "<=", lambda x, y: x <= y),
    ):
        if bound is not None and not (math.isfinite(v) and ok(v, bound)):
            if p.kind is int:
                return f"must be an integer{_range(b)} (got {value!r})"
            why = f": {b.why}" if op == "<=" and b.why else ""
            return f"must be {op} {bound:g} (got {value}){why}"
    if not math.isfinite(v):
        return f"must be a finite number (got {value})"
    return None


def _range(b: Bounds) -> str:
    parts = [f"{op} {v:g}" for v, op in ((b.gt, ">"), (b.ge, ">="), (b.lt, "<"), (b.le, "<="))
             if v is not None]  # fmt: skip
    return f" {' and '.join(parts)}" if parts else ""


def check_params(obj: Any) -> None:
    """ValueError ``"name must be > 0 (got -1.0)"`` for the first parameter of ``obj`` (a
    dataclass instance) that its declaration refuses."""
    for p in params_of(type(obj)):
        msg = problem(p, getattr(obj, p.name))
        if msg is not None:
            raise ValueError(f"{p.name} {msg}")
