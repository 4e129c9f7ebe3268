"""Lloyd's algorithm on a centroidal Voronoi tessellation (Cortés, Martínez, Karataş & Bullo
2004): each agent moves toward the centroid of its Voronoi cell under a density φ,

    u_i = k (C_i − p_i),   C_i = ∫_{V_i} q φ dq / ∫_{V_i} φ dq,

which descends the locational cost H = Σ_i ∫_{V_i} ‖q − p_i‖² φ dq. φ is the mission's desired
DF D* (``lloyd_density = "desired"``) or its unmet part max(0, E) (``"error"``). An agent whose
cell holds no demand (M_i = 0) stays where it is: Lloyd has no pull from afar. The cells are
found on the grid cells where φ > 0 only (:mod:`dfswarm.core.voronoi`), O(G) per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.limits import GAIN
from ...core.params import check_params, param
from ...core.voronoi import voronoi_cells
from .base import Gains, LawState
from .baseline import DENSITIES, baseline_modes, demand

if TYPE_CHECKING:
    from ...core.fields import Fields


@dataclass(frozen=True)
class LloydLaw(Gains):
    # 1/s; the discrete step moves a fraction k·dt of the way (≤ 1)
    """Lloyd's algorithm (Cortés et al. 2004): each agent moves toward the centroid of its
    Voronoi cell under the density φ (D*, or max(0, E))."""

    lloyd_gain: float = param(
        1.0,
        gt=0,
        doc="Lloyd: gain towards the centroid of the agent's Voronoi cell [1/s].",
        limit=GAIN,
    )
    lloyd_density: str = param(
        "desired",
        choices=DENSITIES,
        doc="Lloyd: the cells' density φ, D* (desired) or max(0, E) (error).",
    )
    name: ClassVar[str] = "lloyd"

    def __post_init__(self) -> None:
        check_params(self)

    def requires_global(self) -> str | None:
        """The unmet density max(0, E) is the global error field: agents acting on their own
        estimates (decentralised knowledge) have no such field."""
        if self.lloyd_density == "error":
            return "lloyd_density = 'error' reads the global error field E"
        return None

    def init(self, n: int) -> LawState:
        """The initial state for ``n`` agents (every mode ``baseline``)."""
        return LawState(baseline_modes(n))

    def cells(self, field: Fields, agents: np.ndarray):
        """The agents' Voronoi cells (on the cells where φ > 0) and φ itself."""
        phi = demand(field, self.lloyd_density)
        grid = field.engine.grid
        support = np.flatnonzero(phi > 0.0)
        X, Y = field.engine.mesh()
        centres = np.column_stack([X.ravel()[support], Y.ravel()[support]])
        p = field.positions[np.asarray(agents)]
        return voronoi_cells(grid, p, phi.ravel()[support], centres), phi

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        agents = np.asarray(agents)
        cells, _ = self.cells(field, agents)
        p = field.positions[agents]
        u = self.lloyd_gain * (cells.centroid - p)
        u[~np.isfinite(u).all(axis=1)] = 0.0  # no demand in the cell: stay
        return u, np.zeros(len(agents)), LawState(baseline_modes(len(agents)))
