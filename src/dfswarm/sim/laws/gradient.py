"""Gradient law (Eq. 8): u_i = −α ∂J/∂p_i = α ∫ ∂D_i/∂p_i f′(E) σ dq."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.params import check_params, param
from .base import GRADIENT, Gains, LawState

if TYPE_CHECKING:
    from ...core.binding import Local
    from ...core.fields import Fields


@dataclass(frozen=True)
class GradientLaw(Gains):
    """Steepest descent of the mission cost. ``alpha_heading`` turns oriented footprints
    (θ̇ = −α_θ ∂J/∂θ); it defaults to ``alpha``."""

    alpha: float = param(1.0, gt=0, doc="gradient gain")
    alpha_heading: float | None = param(None, ge=0, doc="heading gain (default: alpha)")
    name: ClassVar[str] = "gradient"

    def __post_init__(self) -> None:
        check_params(self)

    def init(self, n: int) -> LawState:
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        loc = field.local(agents, 0.0)
        return (
            self.command(loc),
            self.turn(loc),
            LawState(np.full(len(agents), GRADIENT, dtype=np.int8)),
        )

    def command(self, loc: Local) -> np.ndarray:
        """u = α·(−∂J/∂p) (Eq. 8) from the agents' integrals."""
        return self.alpha * loc.descent

    def command_from(
        self, loc: Local, pull: np.ndarray, near: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(u, mode) from per-agent quantities (see :meth:`SwitchingLaw.command_from`)."""
        return self.command(loc), np.full(len(loc.descent), GRADIENT, dtype=np.int8)

    def turn(self, loc: Local) -> np.ndarray:
        a = self.alpha if self.alpha_heading is None else self.alpha_heading
        return a * loc.descent_heading
