"""Potential-field law (Eq. 15), scaled by an overall gain β:

    u_i = β ∫_Q γ_PF (q − p_i)/d · max(0, E(q)) σ(q) / (γ_D + γ_PF² d²) dq,   d = |q − p_i|.

β = 1 is the paper's law. Far from the error the integrand decays like 1/(γ_PF d), so on the
paper's scale (targets of total capability ≈ 3 units at 10–15 units) the paper's law moves at
≈ 0.2–0.3 units/s and needs minutes to arrive. The default β = 4 brings that to about one
unit per second, which lets a switching mission of the paper's size converge within a minute,
while the speed near a target (where the gradient law takes over) stays stable at dt = 0.05.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import POTENTIAL, LawState, check_gain

DEFAULT_BETA = 4.0


@dataclass(frozen=True)
class PotentialLaw:
    beta: float = DEFAULT_BETA
    gamma_pf: float = 1.0
    gamma_d: float = 1e-6
    name: str = "potential"

    def __post_init__(self) -> None:
        check_gain("beta", self.beta)
        check_gain("gamma_pf", self.gamma_pf)
        check_gain("gamma_d", self.gamma_d)

    def gains(self) -> dict[str, float | None]:
        return {"beta": self.beta, "gamma_pf": self.gamma_pf, "gamma_d": self.gamma_d}

    def init(self, n: int) -> LawState:
        return LawState(np.full(n, POTENTIAL, dtype=np.int8))

    def step(self, state, field, agents):
        u = self.command(field, agents)
        return u, np.zeros(len(agents)), LawState(np.full(len(agents), POTENTIAL, dtype=np.int8))

    def command(self, field, agents) -> np.ndarray:
        return self.beta * field.potential(agents, self.gamma_pf, self.gamma_d)
