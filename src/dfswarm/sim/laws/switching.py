"""Switching law (Section 4.3, Eq. 16).

Each agent measures C_i^R = ∫_{|q−p_i|≤R} (E(q) + D_i(p_i, q)) dq, the error it could take
up near itself. If C_i^R ≤ γ ∫_Q D_i dq it is not contributing enough and follows the
potential-field law; otherwise it follows the gradient law. (A sentence in Section 5 words the
rule the other way round; Eq. 16 and Section 4.3 are followed here.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .base import GRADIENT, POTENTIAL, LawState, check_gain
from .gradient import GradientLaw
from .potential import PotentialLaw

if TYPE_CHECKING:
    from ...core.engine import FieldState


@dataclass(frozen=True)
class SwitchingLaw:
    gamma: float = 0.4
    neighborhood: float = 2.0
    gradient: GradientLaw = field(default_factory=GradientLaw)
    potential: PotentialLaw = field(default_factory=PotentialLaw)
    name: str = "switching"

    def __post_init__(self) -> None:
        check_gain("gamma", self.gamma, strict=False)
        check_gain("neighborhood", self.neighborhood)

    def gains(self) -> dict[str, float | None]:
        return {
            "gamma": self.gamma,
            "neighborhood": self.neighborhood,
            **self.gradient.gains(),
            **self.potential.gains(),
        }

    def init(self, n: int) -> LawState:
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def modes(self, loc) -> np.ndarray:
        """POTENTIAL where C_i^R ≤ γ ∫ D_i dq, GRADIENT elsewhere."""
        weak = loc.contribution <= self.gamma * loc.capacity
        return np.where(weak, POTENTIAL, GRADIENT).astype(np.int8)

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        agents = np.asarray(agents)
        loc = field.local(agents, self.neighborhood)
        mode = self.modes(loc)
        u = self.gradient.command(loc)
        turn = np.where(mode == GRADIENT, self.gradient.turn(loc), 0.0)
        pf = mode == POTENTIAL
        if pf.any():
            u[pf] = self.potential.command(field, agents[pf])
            turn[pf] = self.potential.turn(field.headings[agents[pf]], u[pf])
        return u, turn, LawState(mode)
