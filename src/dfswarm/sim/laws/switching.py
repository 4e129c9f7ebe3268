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
        index = _demand_index(field.engine.grid, dstar)
        if index is not None:
            out |= index.near(points, radius * (1 + 1e-12))
    return out


class _DemandIndex:
    """Which points have a cell centre with D* > 0 strictly within a distance: a k-d tree of
    the *edge* cells of {D* > 0} (those with a 4-neighbour, or the border, outside it) and the
    point's own cell. Exact: the nearest cell of the set to a point is either an edge cell or
    a cell whose four neighbours are in the set — and such a cell's Voronoi region within the
    set is its own square, so it is the point's own cell. Far cheaper to build than a tree of
    every demand cell (a perimeter, not an area)."""

    def __init__(self, grid, pos: np.ndarray) -> None:
        from scipy.spatial import cKDTree

        inner = pos.copy()
        inner[0, :] = inner[-1, :] = False
        inner[:, 0] = inner[:, -1] = False
        inner[1:-1, 1:-1] &= pos[:-2, 1:-1] & pos[2:, 1:-1] & pos[1:-1, :-2] & pos[1:-1, 2:]
        i, j = np.nonzero(pos & ~inner)
        self.pos = pos
        self.xs, self.ys = grid.xs, grid.ys
        self.frame = (grid.origin[0], grid.origin[1], grid.dx, grid.dy, grid.nx - 1, grid.ny - 1)
        self.tree = cKDTree(np.column_stack([self.xs[i], self.ys[j]])) if i.size else None

    def near(self, points: np.ndarray, bound: float) -> np.ndarray:
        """(n,) whether a cell of the set lies at a distance < ``bound`` of each point."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0, dx, dy, imax, jmax = self.frame
        if len(p) <= 16:  # a few points (the usual): the same arithmetic, without NumPy's calls
            out = np.zeros(len(p), dtype=bool)
            b2 = bound * bound
            for a, (x, y) in enumerate(p.tolist()):
                i = min(max(round((x - x0) / dx), 0), imax)  # both round half to even
                j = min(max(round((y - y0) / dy), 0), jmax)
                ox, oy = x - float(self.xs[i]), y - float(self.ys[j])
                out[a] = bool(self.pos[i, j]) and ox * ox + oy * oy < b2
        else:
            i = np.clip(np.rint((p[:, 0] - x0) / dx), 0, imax).astype(np.intp)
            j = np.clip(np.rint((p[:, 1] - y0) / dy), 0, jmax).astype(np.intp)
            ox, oy = p[:, 0] - self.xs[i], p[:, 1] - self.ys[j]
            out = self.pos[i, j] & (ox * ox + oy * oy < bound * bound)
        rest = np.flatnonzero(~out)
        if self.tree is not None and rest.size:  # the others: the nearest edge cell
            out[rest] = np.isfinite(self.tree.query(p[rest], distance_upper_bound=bound)[0])
        return out


_INDEX: dict[int, tuple[np.ndarray, Any]] = {}  # id(D*) -> (D*, its _DemandIndex or None)


def _demand_index(grid, dstar: np.ndarray) -> _DemandIndex | None:
    """The demand index of D* (None: no demand), kept while the same (static) D* comes."""
    hit = _INDEX.get(id(dstar))
    if hit is not None and hit[0] is dstar:
        return hit[1]
    pos = dstar > 0
    index = _DemandIndex(grid, pos) if pos.any() else None
    if len(_INDEX) >= 16:  # moving targets give a new D* every step
        _INDEX.clear()
    _INDEX[id(dstar)] = (dstar, index)
    return index
