"""The discretised domain Q: a box in R² cut into a cell-centred grid.

Fields on the grid are arrays of shape ``(nx, ny)`` indexed ``[i, j]`` with cell centre
``(xs[i], ys[j])``. Integrals over Q are sums of cell values times the cell area.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A box ``[[xmin, xmax], [ymin, ymax]]`` with square-ish cells of about ``spacing``.

    The number of cells per axis is ``round(width / spacing)`` (at least 1); the actual cell
    sizes ``dx`` and ``dy`` divide the box exactly, so the domain is always covered.
    """

    bounds: tuple[tuple[float, float], tuple[float, float]]
    spacing: float
    nx: int = field(init=False)
    ny: int = field(init=False)
    dx: float = field(init=False)
    dy: float = field(init=False)

    def __post_init__(self) -> None:
        (x0, x1), (y0, y1) = self.bounds
        if not (np.isfinite([x0, x1, y0, y1]).all() and x1 > x0 and y1 > y0):
            raise ValueError(f"bounds must be finite with min < max (got {self.bounds})")
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise ValueError(f"spacing must be > 0 (got {self.spacing})")
        object.__setattr__(self, "bounds", ((float(x0), float(x1)), (float(y0), float(y1))))
        nx = max(1, round((x1 - x0) / self.spacing))
        ny = max(1, round((y1 - y0) / self.spacing))
        object.__setattr__(self, "nx", int(nx))
        object.__setattr__(self, "ny", int(ny))
        object.__setattr__(self, "dx", (x1 - x0) / nx)
        object.__setattr__(self, "dy", (y1 - y0) / ny)

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``: cells along x and along y."""
        return (self.nx, self.ny)

    @property
    def size(self) -> int:
        """The number of cells, nx · ny."""
        return self.nx * self.ny

    @property
    def cell_area(self) -> float:
        """The area of one cell, dx · dy."""
        return self.dx * self.dy

    @property
    def origin(self) -> tuple[float, float]:
        """Centre of cell ``[0, 0]``."""
        return (self.bounds[0][0] + 0.5 * self.dx, self.bounds[1][0] + 0.5 * self.dy)

    @property
    def xs(self) -> np.ndarray:
        """The x coordinates of the cell centres, (nx,)."""
        return self.origin[0] + self.dx * np.arange(self.nx)

    @property
    def ys(self) -> np.ndarray:
        """The y coordinates of the cell centres, (ny,)."""
        return self.origin[1] + self.dy * np.arange(self.ny)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates, each of shape ``(nx, ny)``."""
        return np.meshgrid(self.xs, self.ys, indexing="ij")

    def integrate(self, values: np.ndarray) -> float:
        """∫_Q values dq, as a sum times the cell area."""
        return float(np.sum(values) * self.cell_area)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which of the ``(n, 2)`` points lie in the closed box."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        (x0, x1), (y0, y1) = self.bounds
        return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)

    def clip(self, points: np.ndarray) -> np.ndarray:
        """Project points onto the closed box (a step that would leave Q ends on its edge)."""
        (x0, x1), (y0, y1) = self.bounds
        out = np.array(points, dtype=float, copy=True)
        # max then min, as np.clip computes them, without its Python wrapper (a few agents'
        # step spent more in np.clip's dispatch than in the clipping)
        np.maximum(out, (x0, y0), out=out)
        np.minimum(out, (x1, y1), out=out)
        return out

    def window(self, center: tuple[float, float], radius: float) -> tuple[slice, slice]:
        """Index slices of the cells whose centres may lie within ``radius`` of ``center``."""
        ox, oy = self.origin
        i0 = max(0, int(np.floor((center[0] - radius - ox) / self.dx)))
        i1 = min(self.nx, int(np.ceil((center[0] + radius - ox) / self.dx)) + 1)
        j0 = max(0, int(np.floor((center[1] - radius - oy) / self.dy)))
        j1 = min(self.ny, int(np.ceil((center[1] + radius - oy) / self.dy)) + 1)
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))
