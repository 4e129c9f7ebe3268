"""Spectral multiscale coverage (Mathew & Mezić 2011): the swarm's time-averaged visits are
driven toward a density μ, here D* normalised to ∫μ = 1, in the metric

    Φ(t) = Σ_k Λ_k (c_k(t) − μ_k)²,   c_k(t) = (1 / ∫_0^t N dτ) Σ_j ∫_0^t f_k(x_j(τ)) dτ,

with the cosine basis f_k of :mod:`dfswarm.core.ergodic` (``ergodic_coefficients`` per axis).
The feedback law is u_j = −u_max B_j / ‖B_j‖, B_j = Σ_k Λ_k S_k ∇f_k(x_j),
S_k = Σ_j ∫_0^t f_k(x_j) dτ − μ_k ∫_0^t N dτ. The integrals are carried in the law's state
(left Riemann sums over the simulator's steps; a lost agent just stops adding to them).
SMC keeps moving by design: it sweeps the demand rather than parking on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.ergodic import CosineBasis
from ...core.limits import SPEED
from ...core.params import check_params, param
from .base import Gains
from .baseline import baseline_modes, demand

if TYPE_CHECKING:
    from ...core.fields import Fields


@dataclass(frozen=True)
class ErgodicState:
    """The ergodic law's memory: the time and the agents' accumulated visits per basis function."""

    mode: np.ndarray
    time: float = 0.0  # the time of the last step
    visits: np.ndarray | None = None  # Σ_j ∫ f_k(x_j) dτ, (K, K)
    exposure: float = 0.0  # ∫ N dτ
    last: np.ndarray | None = None  # Σ_j f_k(x_j) at the last step (added on the next)
    last_n: int = 0  # how many agents added to ``last``
    metric: float = float("nan")  # Φ at the last step (time-averaged statistics so far)
    target: tuple | None = None  # (key of a static D*, its μ_k): computed once, not per step


@dataclass(frozen=True)
class ErgodicLaw(Gains):
    """Spectral multiscale coverage (Mathew & Mezić 2011) towards D* normalised to a density.

    A cosine basis with ``ergodic_coefficients`` functions per axis on the grid; agents move
    at ``ergodic_speed``."""

    ergodic_coefficients: int = param(
        10, ge=1, le=64, doc="Ergodic: cosine basis functions per axis."
    )
    ergodic_speed: float = param(
        1.0, gt=0, doc="Ergodic: the agents' speed [length/s].", limit=SPEED
    )
    name: ClassVar[str] = "ergodic"

    def __post_init__(self) -> None:
        check_params(self)
        object.__setattr__(self, "ergodic_coefficients", int(self.ergodic_coefficients))

    def init(self, n: int) -> ErgodicState:
        """The initial state for ``n`` agents (no visits yet)."""
        return ErgodicState(baseline_modes(n))

    def step(
        self, state: ErgodicState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, ErgodicState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        agents = np.asarray(agents)
        basis = CosineBasis(field.engine.grid, self.ergodic_coefficients)
        n = len(agents)
        # a static D* is the same cached array every step (the engine keeps it alive)
        static = all(t.is_static for t in field.engine.tasks)
        key = (tuple(id(d) for d in field.desired), id(field.engine)) if static else None
        if key is not None and state.target is not None and state.target[0] == key:
            mu = state.target[1]
        else:
            phi = demand(field, "desired")
            if not phi.sum() > 0:
                return np.zeros((n, 2)), np.zeros(n), ErgodicState(baseline_modes(n), field.time)
            mu = basis.coefficients(phi)
        f, grad = basis.at(field.positions[agents])
        now = f.sum(axis=0)
        visits, exposure = state.visits, state.exposure
        if visits is None:
            visits = np.zeros_like(mu)
        if state.last is not None:
            dt = field.time - state.time
            visits = visits + dt * state.last
            exposure = exposure + dt * state.last_n
        s = visits - mu * exposure
        b = np.einsum("kl,nkld->nd", basis.weights * s, grad)
        norm = np.hypot(b[:, 0], b[:, 1])
        u = -self.ergodic_speed * b / np.where(norm > 0, norm, 1.0)[:, None]
        metric = basis.metric(visits / exposure, mu) if exposure > 0 else float("nan")
        new = ErgodicState(
            baseline_modes(n), field.time, visits, exposure, now, n, metric, (key, mu)
        )
        return u, np.zeros(n), new
