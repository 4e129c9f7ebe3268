"""The control-law protocol: a strategy object with an explicit state.

``law.init(n)`` gives the law's state for a group of ``n`` agents; ``law.step(state, field,
agents)`` returns ``(u, heading_rate, state)`` for the group's active agents (global agent
indices ``agents``), reading what it needs from ``field`` (a
:class:`dfswarm.core.engine.FieldState`: −∂J/∂p, C_i^R, the potential-field integral, …).
The simulator carries the returned state into the group's next step; a law that keeps
per-agent memory keys it by global agent index (the active set may shrink or grow). Laws are
pure: no I/O, no hidden state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..state import Mode

if TYPE_CHECKING:
    from ...core.engine import FieldState

GRADIENT, POTENTIAL, INACTIVE = int(Mode.GRADIENT), int(Mode.POTENTIAL), int(Mode.INACTIVE)
BASELINE = int(Mode.BASELINE)


@dataclass(frozen=True)
class LawState:
    """Per-agent mode of the last step (GRADIENT or POTENTIAL)."""

    mode: np.ndarray


@runtime_checkable
class Law(Protocol):
    """The interface of a control law: a name, its gains, an initial state and a step."""

    @property
    def name(self) -> str:
        """The law's name (``gradient``, ``potential``, ``switching``, ...)."""

    def init(self, n: int) -> LawState:
        """The law's initial state for ``n`` agents (their modes, and any memory of its own)."""

    def gains(self) -> dict[str, float | None]:
        """The law's gains, by their ``[controller]`` keys."""

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""


def check_gain(name: str, value: float, *, strict: bool = True) -> float:
    """``value`` as a float if it is finite and > 0 (``strict=False``: ≥ 0), else ValueError."""
    value = float(value)
    ok = np.isfinite(value) and (value > 0 if strict else value >= 0)
    if not ok:
        raise ValueError(f"{name} must be {'> 0' if strict else '>= 0'} (got {value})")
    return value
