"""The control-law protocol: a strategy object with an explicit state.

``law.init(n)`` gives the law's state for ``n`` agents; ``law.step(state, field, agents)``
returns ``(u, heading_rate, state)`` for the agents with the given indices, reading what it
needs from ``field`` (a :class:`dfswarm.engine.FieldState`: −∂J/∂p, C_i^R, the
potential-field integral, …). Laws are pure: no I/O, no hidden state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..engine import FieldState

GRADIENT, POTENTIAL = 0, 1
INACTIVE = -1
MODE_NAMES = {GRADIENT: "gradient", POTENTIAL: "potential", INACTIVE: "inactive"}


@dataclass(frozen=True)
class LawState:
    """Per-agent mode of the last step (GRADIENT or POTENTIAL)."""

    mode: np.ndarray


@runtime_checkable
class Law(Protocol):
    name: str

    def init(self, n: int) -> LawState: ...

    def gains(self) -> dict[str, float | None]: ...

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]: ...


def check_gain(name: str, value: float, *, strict: bool = True) -> float:
    value = float(value)
    ok = np.isfinite(value) and (value > 0 if strict else value >= 0)
    if not ok:
        raise ValueError(f"{name} must be {'> 0' if strict else '>= 0'} (got {value})")
    return value
