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
        return {"alpha": self.alpha, "alpha_heading": self.alpha_heading}

    def init(self, n: int) -> LawState:
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        loc = field.local(agents, 0.0)
        return (
            self.command(loc),
            self.turn(loc),
            LawState(np.full(len(agents), GRADIENT, dtype=np.int8)),
        )

    def command(self, loc) -> np.ndarray:
        return self.alpha * loc.descent

    def turn(self, loc) -> np.ndarray:
        a = self.alpha if self.alpha_heading is None else self.alpha_heading
        return a * loc.descent_heading
