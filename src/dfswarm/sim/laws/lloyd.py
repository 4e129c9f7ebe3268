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
from ...core.voronoi import geometric_centroids, voronoi_cells
from .base import LawState, check_gain
from .baseline import DENSITIES, baseline_modes, demand

if TYPE_CHECKING:
    from ...core.engine import FieldState

EMPTY = ("centroid", "stay")


@dataclass(frozen=True)
class LloydLaw:
    lloyd_gain: float = 1.0  # 1/s; the discrete step moves a fraction k·dt of the way (≤ 1)
    lloyd_density: str = "desired"
    lloyd_empty: str = "centroid"  # an agent whose cell holds no demand: "centroid" or "stay"
    name: ClassVar[str] = "lloyd"

    def __post_init__(self) -> None:
        check_gain("lloyd_gain", self.lloyd_gain)
        if self.lloyd_density not in DENSITIES:
            raise ValueError(
                f"lloyd_density must be one of {', '.join(DENSITIES)} (got {self.lloyd_density!r})"
            )
        if self.lloyd_empty not in EMPTY:
            raise ValueError(
                f"lloyd_empty must be one of {', '.join(EMPTY)} (got {self.lloyd_empty!r})"
            )

    def gains(self) -> dict[str, float | None]:
        return {"lloyd_gain": self.lloyd_gain}

    def init(self, n: int) -> LawState:
        return LawState(baseline_modes(n))

    def cells(self, field: FieldState, agents: np.ndarray):
        """The agents' Voronoi cells (on the cells where φ > 0) and φ itself."""
        phi = demand(field, self.lloyd_density)
        grid = field.engine.grid
        p = field.positions[np.asarray(agents)]
        use_threads(field.engine.threads, grid.size)
        return voronoi_cells(grid, p, phi, positive=True), phi

    def step(
        self, state: LawState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, LawState]:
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
