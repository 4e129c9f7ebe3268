"""Gradient law (Eq. 8): u_i = −α ∂J/∂p_i = α ∫ ∂D_i/∂p_i f′(E) σ dq."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.limits import GAIN
from ...core.params import check_params, param
from .base import GRADIENT, Gains, LawState

if TYPE_CHECKING:
    from ...core.binding import Local
    from ...core.fields import Fields


@dataclass(frozen=True)
class GradientLaw(Gains):
    """Steepest descent of the mission cost. ``alpha_heading`` turns oriented footprints
    (θ̇ = −α_θ ∂J/∂θ); it defaults to ``alpha``."""

    alpha: float = param(
        1.0, gt=0, doc="Gain α of the gradient law u = −α ∂J/∂p (Eq. 8).", limit=GAIN
    )
    alpha_heading: float | None = param(
        None,
        ge=0,
        doc="Gain α_θ of an oriented footprint's heading under the gradient law (default: alpha).",
        limit=GAIN,
    )
    name: ClassVar[str] = "gradient"

    def __post_init__(self) -> None:
        check_params(self)

    def init(self, n: int) -> LawState:
        """The initial state for ``n`` agents (every mode ``gradient``)."""
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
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
        """θ̇ = α_θ · (−∂J/∂θ) for oriented footprints (α_θ defaults to α)."""
        a = self.alpha if self.alpha_heading is None else self.alpha_heading
        return a * loc.descent_heading
