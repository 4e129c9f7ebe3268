"""Gradient law (Eq. 8): u_i = −α ∂J/∂p_i = α ∫ ∂D_i/∂p_i f′(E) σ dq."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .base import GRADIENT, LawState, check_gain

if TYPE_CHECKING:
    from ...core.engine import FieldState


@dataclass(frozen=True)
class GradientLaw:
    """Steepest descent of the mission cost. ``alpha_heading`` turns oriented footprints
    (θ̇ = −α_θ ∂J/∂θ); it defaults to ``alpha``."""

    alpha: float = 1.0
    alpha_heading: float | None = None
    name: ClassVar[str] = "gradient"

    def __post_init__(self) -> None:
        check_gain("alpha", self.alpha)
        if self.alpha_heading is not None:
            check_gain("alpha_heading", self.alpha_heading, strict=False)

    def gains(self) -> dict[str, float | None]:
        """The law's gains, by their ``[controller]`` keys."""
        return {"alpha": self.alpha, "alpha_heading": self.alpha_heading}

    def init(self, n: int) -> LawState:
        """The initial state for ``n`` agents (every mode ``gradient``)."""
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        loc = field.local(agents, 0.0)
        return (
            self.command(loc),
            self.turn(loc),
            LawState(np.full(len(agents), GRADIENT, dtype=np.int8)),
        )

    def command(self, loc) -> np.ndarray:
        """u = α · (−∂J/∂p) from the local integrals ``loc`` (Eq. 8)."""
        return self.alpha * loc.descent

    def turn(self, loc) -> np.ndarray:
        """θ̇ = α_θ · (−∂J/∂θ) for oriented footprints (α_θ defaults to α)."""
        a = self.alpha if self.alpha_heading is None else self.alpha_heading
        return a * loc.descent_heading
