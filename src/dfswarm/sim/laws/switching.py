"""Switching law (Section 4.3, Eq. 16).

Each agent measures C_i^R = ∫_{|q−p_i|≤R} (E(q) + D_i(p_i, q)) dq, the error it could take
up near itself. If C_i^R ≤ γ ∫_Q D_i dq it is not contributing enough and follows the
potential-field law; otherwise it follows the gradient law. (A sentence in Section 5 words the
rule the other way round; Eq. 16 and Section 4.3 are followed here.)

Cruise speed (not in the paper). The potential field of Eq. 15 decays like 1/d², so an agent in
potential-field mode far from the uncovered error crawls: at 14 units from one lost target of
the paper's size it moves at ≈ 0.15 units/s even with β = 10, and takes well over a minute. A
vehicle has a cruise speed: in potential-field mode a command weaker than ``cruise_speed`` is
raised to it, keeping its direction (u ← c·u/|u| when 0 < |u| < c). Only agents that contribute
too little where they are (Eq. 16) are in that mode, and only those with no demand (D* > 0)
within R/2 (half the neighbourhood) are raised, so an agent holding its target, or sharing one
(two agents on one target are both in potential-field mode), is never pushed away at cruise
speed: raising them too made such a pair shuttle between the pull of the far error and of the
error their own step opens behind them (measured on the bundled ``loss`` mission). Near demand
the field is strong (> c) or the agent switches to the gradient law, so the paper's law decides
the approach. Default c = 1 unit/s (a target 14 units away is reached in about 15 s); 0 turns
it off and gives the paper's law. The pure potential-field law (law = "potential") has no
switch to tell a far agent from one sitting on a target it has nearly cancelled, so it keeps
the paper's magnitude.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...core.limits import LENGTH, RATIO, SPEED
from ...core.params import check_params, param
from .base import GRADIENT, POTENTIAL, Gains, LawState
from .gradient import GradientLaw
from .potential import PotentialLaw

DEFAULT_CRUISE_SPEED = 1.0  # units/s (see the module docstring)
SPLIT_LOCAL = 64  # from this many agents, −∂J/∂p only for those in gradient mode

if TYPE_CHECKING:
    from ...core.binding import Local
    from ...core.fields import Fields


@dataclass(frozen=True)
class SwitchingLaw(Gains):
    """The switching law (Eq. 16): potential field where C_i^R ≤ γ ∫ D_i dq, gradient elsewhere.

    ``cruise_speed`` is the least speed of a potential-field agent with no demand within half
    its neighbourhood (0: the paper's law)."""

    gamma: float = param(
        0.4,
        ge=0,
        doc="Switching threshold γ: potential field when C_i^R ≤ γ ∫ D_i dq (Eq. 16).",
        limit=RATIO,
    )
    neighborhood: float = param(
        2.0,
        gt=0,
        doc="Switching neighbourhood R over which C_i^R is integrated (Eq. 16) [length].",
        limit=LENGTH,
    )
    cruise_speed: float = param(
        DEFAULT_CRUISE_SPEED,
        ge=0,
        doc="Least speed of a potential-field agent with no demand within R/2 (0: the paper's "
        "law) [length/s].",
        limit=SPEED,
    )
    gradient: GradientLaw = field(default_factory=GradientLaw)
    potential: PotentialLaw = field(default_factory=PotentialLaw)
    name: ClassVar[str] = "switching"

    def __post_init__(self) -> None:
        check_params(self)

    def init(self, n: int) -> LawState:
        """The initial state for ``n`` agents (every mode ``gradient``)."""
        return LawState(np.full(n, GRADIENT, dtype=np.int8))

    def modes(self, loc: Local) -> np.ndarray:
        """POTENTIAL where C_i^R ≤ γ ∫ D_i dq, GRADIENT elsewhere."""
        weak = loc.contribution <= self.gamma * loc.capacity
        return np.where(weak, POTENTIAL, GRADIENT).astype(np.int8)

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        agents = np.asarray(agents)
        if len(agents) >= SPLIT_LOCAL and field.descent_optional:
            # the rule needs C_i^R and ∫D_i of every agent, −∂J/∂p only of those it sends to
            # the gradient law (the same bits as computing them all at once; for a few agents
            # the second call costs more than it saves)
            loc = field.local(agents, self.neighborhood, descent=False)
            mode = self.modes(loc)
            u, turn = np.zeros((len(agents), 2)), np.zeros(len(agents))
            grad = mode == GRADIENT
            if grad.any():
                near = field.local(agents[grad])
                u[grad] = self.gradient.command(near)
                turn[grad] = self.gradient.turn(near)
        else:
            loc = field.local(agents, self.neighborhood)
            mode = self.modes(loc)
            u = self.gradient.command(loc)
            turn = np.where(mode == GRADIENT, self.gradient.turn(loc), 0.0)
        pf = mode == POTENTIAL
        if pf.any():
            u[pf] = self.cruise(self.potential.command(field, agents[pf]), field, agents[pf])
            turn[pf] = self.potential.turn(field.headings[agents[pf]], u[pf])
        return u, turn, LawState(mode)

    def cruise(self, u: np.ndarray, field: Fields, agents: np.ndarray) -> np.ndarray:
        """Potential-field commands weaker than the cruise speed, raised to it, for agents with
        no demand (D* > 0) within R/2."""
        r = self.neighborhood / 2
        return self.raise_to_cruise(
            u, lambda rows: ~demand_near(field, field.positions[agents[rows]], r)
        )

    def raise_to_cruise(
        self, u: np.ndarray, free: Callable[[np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """The cruise rule on potential-field commands ``u`` (changed in place and returned):
        those weaker than the cruise speed, raised to it where ``free(rows)`` (asked only for
        those rows) is True — no demand within R/2."""
        c = self.cruise_speed
        if c <= 0:
            return u  # the paper's law, bit for bit
        sp = np.hypot(u[:, 0], u[:, 1])
        weak = np.flatnonzero((sp > 0) & (sp < c))
        if weak.size:
            weak = weak[free(weak)]
            u[weak] *= (c / sp[weak])[:, None]
        return u

    def command_from(
        self, loc: Local, pull: np.ndarray, near: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(u, mode) from per-agent quantities, as :meth:`step` computes them: ``loc`` the
        agents' integrals (C_i^R over this law's neighbourhood), ``pull`` the potential-field
        integral (Eq. 15 with β = 1, this law's γ_PF, γ_D), ``near`` whether demand lies within
        R/2. For callers that have these already (the learning environments' expert)."""
        mode = self.modes(loc)
        u = self.gradient.command(loc)
        pf = mode == POTENTIAL
        u_pf = self.raise_to_cruise(self.potential.scale(pull[pf]), lambda r: ~near[pf][r])
        u[pf] = u_pf
        return u, mode


def demand_near(field: Fields, points: np.ndarray, radius: float) -> np.ndarray:
    """(n,) True where some task's desired DF is > 0 at a cell centre within ``radius``."""
    out = np.zeros(len(points), dtype=bool)
    for dstar in field.desired:
        tree = _demand_tree(field.engine.grid, dstar)
        if tree is not None:
            out |= np.isfinite(tree.query(points, distance_upper_bound=radius * (1 + 1e-12))[0])
    return out


_TREES: dict[int, tuple[np.ndarray, Any]] = {}  # id(D*) -> (D*, k-d tree of its cells > 0)


def _demand_tree(grid, dstar: np.ndarray):
    """A k-d tree of the cell centres where D* > 0, kept while the same (static) D* comes."""
    hit = _TREES.get(id(dstar))
    if hit is not None and hit[0] is dstar:
        return hit[1]
    from scipy.spatial import cKDTree

    i, j = np.unravel_index(np.flatnonzero(dstar > 0), dstar.shape)
    tree = cKDTree(np.column_stack([grid.xs[i], grid.ys[j]])) if i.size else None
    if len(_TREES) >= 16:  # moving targets give a new D* every step
        _TREES.clear()
    _TREES[id(dstar)] = (dstar, tree)
    return tree
