"""The control-law contract: a strategy object with an explicit state, its gains declared once.

``law.init(n)`` gives the law's state for a group of ``n`` agents; ``law.step(state, fields,
agents)`` returns ``(u, heading_rate, state)`` for the group's active agents (global agent
indices ``agents``), reading what it needs from ``fields`` — anything that implements
:class:`dfswarm.core.fields.Fields`: the global :class:`~dfswarm.core.engine.FieldState` or,
under decentralised knowledge, :class:`~dfswarm.sim.informed.InformedFields`, each agent on
its own estimate. The simulator carries the returned state into the group's next step; a law
that keeps per-agent memory keys it by global agent index (the active set may shrink or grow).
Laws are pure: no I/O, no hidden state.

A law is a frozen dataclass whose gains are its parameters (:func:`dfswarm.core.params.param`:
type, default and bounds, once); a field holding another law (the switching law's
``gradient``) nests that law's gains. From the declaration come the Python constructor's check,
``gains()``, :func:`make_law` (a law by name from the flat ``[controller]`` keys) and the
mission file's schema of ``[controller]``. :func:`register_law` lets files name a law.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ...core.params import Param, field_hint, params_of
from ...core.registry import Registry
from ..state import BASELINE, GRADIENT, INACTIVE, POTENTIAL

if TYPE_CHECKING:
    from ...core.fields import Fields

__all__ = ["BASELINE", "GRADIENT", "INACTIVE", "LAWS", "POTENTIAL", "Gains", "Law", "LawState",
           "build_law", "gain_params", "law_gains", "law_params", "law_settings", "make_law",
           "needs_global", "register_law"]  # fmt: skip


@dataclass(frozen=True)
class LawState:
    """Per-agent mode of the last step (a :class:`dfswarm.Mode` code, int8)."""

    mode: np.ndarray


@runtime_checkable
class Law(Protocol):
    """The interface of a control law: a name, its gains, an initial state and a step."""

    @property
    def name(self) -> str:
        """The law's name (``gradient``, ``potential``, ``switching``, ...)."""

    def init(self, n: int) -> Any:
        """The law's initial state for ``n`` agents (their modes, and any memory of its own)."""

    def gains(self) -> dict[str, float | None]:
        """The law's gains, by their ``[controller]`` keys."""

    def step(
        self, state: Any, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, Any]:
        """(u (n, 2), heading rate (n,), new state with a ``mode`` array (n,))."""


class Gains:
    """Mixed into a law dataclass: ``gains()`` from its declared parameters."""

    name: ClassVar[str]

    def gains(self) -> dict[str, float | None]:
        """The numeric gains, nested laws' included (what ``summary.json`` lists)."""
        return law_gains(self)


# --------------------------------------------------------------------------- declared gains
def _nested(cls: type) -> Iterator[tuple[str, type]]:
    """(field, law class) of the fields of ``cls`` that hold another law."""
    for f in dataclasses.fields(cls):
        hint = field_hint(cls, f)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and hasattr(hint, "step"):
            yield f.name, hint


def law_params(cls: type) -> tuple[Param, ...]:
    """The flat gains of a law class: its own parameters, then its nested laws'."""
    out = list(params_of(cls))
    for _, sub in _nested(cls):
        out += law_params(sub)
    return tuple(out)


def law_settings(law: Any) -> dict[str, Any]:
    """Every declared parameter of ``law`` (strings too), flat: what rebuilds it by name (a
    law that is not a dataclass: its ``gains()``)."""
    if not dataclasses.is_dataclass(law):
        return dict(law.gains())
    out = {p.name: getattr(law, p.name) for p in params_of(type(law))}
    for name, _ in _nested(type(law)):
        out.update(law_settings(getattr(law, name)))
    return out


def law_gains(law: Any) -> dict[str, float | None]:
    """The numeric parameters of ``law`` (float and int), flat."""
    kinds = {p.name: p.kind for p in law_params(type(law))}
    return {k: v for k, v in law_settings(law).items() if kinds[k] in (float, int)}


def build_law(cls: type, gains: dict[str, Any]) -> Any:
    """``cls`` from flat gains: its own keys and its nested laws' (None and other keys are
    left out: every law reads only its own)."""
    kw: dict[str, Any] = {
        p.name: gains[p.name] for p in params_of(cls) if gains.get(p.name) is not None
    }
    for name, sub in _nested(cls):
        kw[name] = build_law(sub, gains)
    return cls(**kw)


# --------------------------------------------------------------------------- the registry
LAWS: Registry[type] = Registry("law")


def register_law(cls: type, name: str | None = None, *, replace: bool = False) -> type:
    """Let mission files and :func:`make_law` name the law class ``cls`` (by default by its
    ``name``). Its gains join the flat ``[controller]`` table: a gain another law declares
    must be declared alike (same type and bounds). Returns ``cls`` (usable as a decorator)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"register_law: {cls.__name__} must be a dataclass (its gains are fields)")
    for attr in ("init", "step"):
        if not callable(getattr(cls, attr, None)):
            raise TypeError(f"register_law: {cls.__name__} has no {attr}() method")
    key = name or getattr(cls, "name", None)
    if not isinstance(key, str):
        raise TypeError(f"register_law: {cls.__name__} needs a name (a class attribute or name=)")
    others = {p.name: (p, n) for n, c in LAWS.items() if n != key for p in law_params(c)}
    for p in law_params(cls):
        if p.name in others and _shape(others[p.name][0]) != _shape(p):
            raise ValueError(
                f"law {key!r}: gain {p.name!r} is declared differently by law "
                f"{others[p.name][1]!r} (every law reads the one flat [controller] table)"
            )
    LAWS.register(key, cls, replace=replace)
    return cls


def _shape(p: Param) -> tuple:
    b = p.bounds
    return (p.kind, b.gt, b.ge, b.lt, b.le, b.choices)


def gain_params() -> dict[str, Param]:
    """Every registered law's gains by name: the keys of ``[controller]``."""
    out: dict[str, Param] = {}
    for _, cls in LAWS.items():
        for p in law_params(cls):
            out.setdefault(p.name, p)
    return out


def make_law(name: str, **gains: Any) -> Any:
    """Build a registered law by name from flat gains (the keys of the scenario's
    ``[controller]``; keys the law does not read are ignored)."""
    return build_law(LAWS[name], gains)


def needs_global(law: Any) -> str | None:
    """Why ``law`` can only run on global fields (it reads ``Fields.error``), or None.

    A law says so with a ``requires_global()`` method returning the reason (None: it runs on
    any :class:`~dfswarm.core.fields.Fields`)."""
    ask = getattr(law, "requires_global", None)
    return ask() if callable(ask) else None
