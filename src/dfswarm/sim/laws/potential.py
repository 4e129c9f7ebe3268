"""Potential-field law (Eq. 15), scaled by an overall gain β:

    u_i = β ∫_Q γ_PF (q − p_i)/d · max(0, E(q)) σ(q) / (γ_D + γ_PF² d²) dq,   d = |q − p_i|.

β = 1 is the paper's law. Its integrand decays like 1/(γ_PF d²) (the derivative of arctan), so
far from the error it is very weak: one target of the paper (∫E ≈ 3.1) pulls an agent 15 units
away at 3.1/225 ≈ 0.014 units/s, and the trip takes about d³/(3βm) ≈ 6 minutes. The default
β = 10 cuts that to ≈ 36 s, so a switching mission of the paper's size converges within a
minute. Larger β is faster still, but near a target the law's stiffness grows like β and, at
dt = 0.05, the pure potential-field law starts to chatter: on the Fig. 4a setting β = 10 drives
the cost to 0, β = 20 leaves it at ≈ 0.1 and β = 40 at ≈ 1.8 (measured, 800 steps).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.limits import GAIN
from ...core.params import check_params, param
from .base import POTENTIAL, Gains, LawState

if TYPE_CHECKING:
    from ...core.fields import Fields

DEFAULT_BETA = 10.0


@dataclass(frozen=True)
class PotentialLaw(Gains):
    """The potential-field law (Eq. 15) with an overall gain β (β = 1 is the paper's law)."""

    beta: float = param(
        DEFAULT_BETA,
        gt=0,
        doc="Overall gain β of the potential-field law (β = 1 is the paper's Eq. 15).",
        limit=GAIN,
    )
    gamma_pf: float = param(
        1.0,
        gt=0,
        doc="γ_PF of the potential-field kernel γ_PF ρ / (d (γ_D + γ_PF² d²)) (Eq. 15).",
        limit=GAIN,
    )
    gamma_d: float = param(
        1e-6,
        gt=0,
        doc="γ_D of the potential-field kernel: keeps it finite near the agent (Eq. 15).",
        limit=GAIN,
    )
    turn_gain: float = param(
        2.0, ge=0, doc="How fast an oriented agent turns to face where it moves [1/s].", limit=GAIN
    )
    name: ClassVar[str] = "potential"

    def __post_init__(self) -> None:
        check_params(self)

    def init(self, n: int) -> LawState:
        """The initial state for ``n`` agents (every mode ``potential``)."""
        return LawState(np.full(n, POTENTIAL, dtype=np.int8))

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        u = self.command(field, agents)
        turn = self.turn(field.headings[agents], u)
        return u, turn, LawState(np.full(len(agents), POTENTIAL, dtype=np.int8))

    def command(self, field: Fields, agents: np.ndarray) -> np.ndarray:
        """u = β Σ_q K(q − p) max(0, E)_q for ``agents`` (Eq. 15), (n, 2)."""
        return self.scale(field.potential(agents, self.gamma_pf, self.gamma_d))

    def scale(self, pull: np.ndarray) -> np.ndarray:
        """u = β·pull, pull = ∫ γ_PF (q − p)/d · max(0, E) σ / (γ_D + γ_PF² d²) dq (Eq. 15)."""
        return self.beta * pull

    def command_from(
        self, loc, pull: np.ndarray, near: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(u, mode) from per-agent quantities (see :meth:`SwitchingLaw.command_from`)."""
        return self.scale(pull), np.full(len(pull), POTENTIAL, dtype=np.int8)

    def turn(self, headings: np.ndarray, u: np.ndarray) -> np.ndarray:
        """An agent on the move faces where it goes: θ̇ = k·wrap(∠u − θ) (oriented DFs only
        feel it). The potential field has no ∂/∂θ of its own to follow."""
        speed = np.hypot(u[:, 0], u[:, 1])
        err = np.angle(np.exp(1j * (np.arctan2(u[:, 1], u[:, 0]) - headings)))
        return np.where(speed > 1e-9, self.turn_gain * err, 0.0)
