"""Lloyd's algorithm on a centroidal Voronoi tessellation (Cortés, Martínez, Karataş & Bullo
2004): each agent moves toward the centroid of its Voronoi cell under a density φ,

    u_i = k (C_i − p_i),   C_i = ∫_{V_i} q φ dq / ∫_{V_i} φ dq,

which descends the locational cost H = Σ_i ∫_{V_i} ‖q − p_i‖² φ dq. φ is the mission's desired
DF D* (``lloyd_density = "desired"``) or its unmet part max(0, E) (``"error"``). An agent whose
cell holds no demand (M_i = 0) has no centroid: by default it heads for its cell's geometric
centroid (``lloyd_empty = "centroid"``), as CoverageControl's CVT controllers do, which moves it
toward its neighbours' demand and never raises H (its cell held none); with ``"stay"`` it
waits where it is until its cell gains demand (Lloyd has no pull from afar). The cells'
masses and centroids count the grid cells where φ > 0 only (:mod:`dfswarm.core.voronoi`:
compiled, O(G + N·G/64²) per step, on the engine's threads).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...core.jit import use_threads
from ...core.limits import GAIN
from ...core.params import check_params, param
from ...core.voronoi import geometric_centroids, voronoi_cells
from .base import Gains, LawState
from .baseline import DENSITIES, baseline_modes, demand

if TYPE_CHECKING:
    from ...core.fields import Fields

EMPTY = ("centroid", "stay")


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
    lloyd_empty: str = param(
        "centroid",
        choices=EMPTY,
        doc="Lloyd: where an agent whose cell holds no demand goes, its cell's geometric "
        "centroid (as CoverageControl does) or nowhere (stay).",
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
        p = field.positions[np.asarray(agents)]
        use_threads(field.engine.threads, grid.size)
        return voronoi_cells(grid, p, phi, positive=True), phi

    def step(
        self, state: LawState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        agents = np.asarray(agents)
        cells, _ = self.cells(field, agents)
        p = field.positions[agents]
        goal = cells.centroid
        empty = ~(cells.mass > 0)
        if self.lloyd_empty == "centroid" and empty.any():
            goal = np.where(empty[:, None], geometric_centroids(field.engine.grid, cells.label,
                                                                len(p)), goal)  # fmt: skip
        u = self.lloyd_gain * (goal - p)
        u[~np.isfinite(u).all(axis=1)] = 0.0  # no demand in the cell (or no cell): stay
        return u, np.zeros(len(agents)), LawState(baseline_modes(len(agents)))
