"""The ground under an aerial mission (``[domain] terrain``): its elevation on the mission grid.

The agents *follow the terrain*: an agent's altitude is its height above the ground under it,
which is what its sensor sees (its footprint is the one at that height, as over flat ground)
and what ``min_altitude`` / ``max_altitude`` bound. The terrain changes no step of the
simulation; it is what turns those heights into altitudes above the terrain's datum, in the
recording (``ground_elevation`` in ``trajectory.nc``) and in the exports (plans in the terrain
frame, tracks and bags at ground elevation + height). What this leaves out: the ground's slope
under a footprint, and the climb that following the terrain takes (∇T · v), which the vehicle's
own terrain following supplies; the run's summary reports its largest such climb rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.grid import Grid


@dataclass(frozen=True, eq=False)
class Terrain:
    """Ground elevation (m above the terrain's datum) at the grid's cell centres.

    ``elevation[i, j]`` is the cell at ``grid.xs[i], grid.ys[j]`` (the fields' layout); a
    file's image (row 0 at the top, +y) is turned into it by :meth:`from_image`.
    """

    grid: Grid
    elevation: np.ndarray  # (nx, ny)
    source: str = ""  # the file it was read from (for a mission's round trip)

    def __post_init__(self) -> None:
        z = np.asarray(self.elevation, dtype=float)
        if z.shape != self.grid.shape:
            raise ValueError(
                f"terrain: {z.shape[0]} x {z.shape[1]} values for a {self.grid.nx} x "
                f"{self.grid.ny} grid (nx x ny)"
            )
        if not np.isfinite(z).all():
            raise ValueError("terrain: every elevation must be finite")
        z = z.copy()
        z.setflags(write=False)
        object.__setattr__(self, "elevation", z)

    @classmethod
    def from_image(cls, grid: Grid, image: np.ndarray, source: str = "") -> Terrain:
        """From an image of the domain: ``(ny, nx)``, row 0 at the top (the largest y)."""
        img = np.asarray(image, dtype=float)
        return cls(grid, img[::-1, :].T, source)

    def image(self) -> np.ndarray:
        """The elevation as an image ``(ny, nx)``, row 0 at the top (what a file holds)."""
        return np.ascontiguousarray(self.elevation.T[::-1, :])

    def at(self, points: np.ndarray) -> np.ndarray:
        """The ground elevation at ``points`` (..., 2): bilinear between the cell centres,
        the edge cells' value beyond them; NaN where a point is NaN."""
        p = np.asarray(points, dtype=float)
        g = self.grid
        ox, oy = g.origin
        fx = np.clip((p[..., 0] - ox) / g.dx, 0.0, g.nx - 1.0)
        fy = np.clip((p[..., 1] - oy) / g.dy, 0.0, g.ny - 1.0)
        bad = np.isnan(fx) | np.isnan(fy)
        fx, fy = np.where(bad, 0.0, fx), np.where(bad, 0.0, fy)
        i0 = np.minimum(np.floor(fx).astype(np.int64), max(g.nx - 2, 0))
        j0 = np.minimum(np.floor(fy).astype(np.int64), max(g.ny - 2, 0))
        i1, j1 = np.minimum(i0 + 1, g.nx - 1), np.minimum(j0 + 1, g.ny - 1)
        tx, ty = fx - i0, fy - j0
        z = self.elevation
        out = (z[i0, j0] * (1 - tx) * (1 - ty) + z[i1, j0] * tx * (1 - ty)
               + z[i0, j1] * (1 - tx) * ty + z[i1, j1] * tx * ty)  # fmt: skip
        return np.where(bad, np.nan, out)
