"""Generated worlds: CoverageControl's default world, built as a dfswarm mission.

CoverageControl (Agarwal & Kumar, KumarRobotics/CoverageControl) draws its default world as a
1024 m × 1024 m map at 1 m per cell whose importance density (IDF) is a sum of 32 circular
Gaussian features, each un-normalised: feature k contributes ``peak_k`` times the probability
mass of N(mean_k, σ_k² I) in a cell, cut off where the cell's midpoint lies farther than
2 σ_k from the mean; the map is then divided by its maximum (``pNorm = 1``). Means are uniform
in the world, σ uniform in [40, 50], peaks uniform in [6, 10], and the robots start uniform in
the square [0, 1024]² (``pRobotInitDist``) with a speed limit of 5 m/s and steps of 1 s
(``coverage_system.cpp``, ``world_idf.h``, ``parameters.h`` of CoverageControl 1.3).

:func:`coverage_control_world` draws the same kind of world from a NumPy seed (not
CoverageControl's Mersenne Twister, so not its draws); :meth:`GaussianWorld.importance`
computes the map in float64 with the same formula (CoverageControl computes it in float32);
:meth:`GaussianWorld.scenario` makes it a mission (the map as D*, the robots as one group).
The benchmarks give the same features and starts to CoverageControl itself, so both run on
one world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.footprints import Footprint, GaussianFootprint
from ..core.grid import Grid
from ..core.tasks import RasterRegion, Task
from ..sim.scenario import AgentGroup, Scenario

# CoverageControl's kLargeEps: means and starts are drawn in (eps, size − eps)
_EDGE = 1e-4


@dataclass(frozen=True, eq=False)
class GaussianWorld:
    """A square world of ``size`` cells of ``resolution`` m whose demand is a sum of circular
    Gaussian features (means (k, 2) in m, σ (k,) in m, peaks (k,)), and robot starts (n, 2)."""

    size: int
    means: np.ndarray
    sigmas: np.ndarray
    peaks: np.ndarray
    starts: np.ndarray
    resolution: float = 1.0
    truncation: float = 2.0  # a feature counts only where |midpoint − mean| ≤ truncation·σ
    max_speed: float = 5.0  # m/s
    dt: float = 1.0  # s

    @property
    def extent(self) -> float:
        return self.size * self.resolution

    @property
    def grid(self) -> Grid:
        return Grid(((0.0, self.extent), (0.0, self.extent)), self.resolution)

    def importance(self, normalise: bool = True) -> np.ndarray:
        """The map, shape (size, size) indexed [ix, iy] (dfswarm's field layout and
        CoverageControl's): each feature's peak times its probability mass in the cell,
        divided by the map's maximum when ``normalise``."""
        from scipy.special import erfc

        n, res = self.size, self.resolution
        edges = res * np.arange(n + 1)
        mid = res * (np.arange(n) + 0.5)
        out = np.zeros((n, n))
        for (mx, my), s, peak in zip(self.means, self.sigmas, self.peaks, strict=True):
            reach = self.truncation * s
            i0, i1 = max(0, int((mx - reach) // res)), min(n, int((mx + reach) // res) + 1)
            j0, j1 = max(0, int((my - reach) // res)), min(n, int((my + reach) // res) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            # mass of N(m, s²) over [a, b] per axis = (erfc((a−m)/(s√2)) − erfc((b−m)/(s√2)))/2
            cx = erfc((edges[i0 : i1 + 1] - mx) / (s * math.sqrt(2.0)))
            cy = erfc((edges[j0 : j1 + 1] - my) / (s * math.sqrt(2.0)))
            gx, gy = 0.5 * (cx[:-1] - cx[1:]), 0.5 * (cy[:-1] - cy[1:])
            tx, ty = (mid[i0:i1] - mx) / s, (mid[j0:j1] - my) / s
            inside = tx[:, None] ** 2 + ty[None, :] ** 2 <= self.truncation**2
            out[i0:i1, j0:j1] += np.where(inside, peak * gx[:, None] * gy[None, :], 0.0)
        top = out.max()
        return out / top if normalise and top > 0 else out

    def scenario(
        self,
        law: Any = "lloyd",
        *,
        footprint: Footprint | None = None,
        duration: float = 200.0,
        starts: np.ndarray | None = None,
    ) -> Scenario:
        """The world as a mission: D* = the normalised map, one group of robots at the starts
        (or ``starts``), speed limit and step as CoverageControl's. ``law``: a law name or
        object. ``footprint``: each robot's DF (default: a Gaussian of amplitude 1, σ 16 m,
        cut at 32 m, the half-side of CoverageControl's 64 m sensor window)."""
        from ..sim.laws import make_law

        fp = footprint or GaussianFootprint(1.0, 16.0 * self.resolution, 32.0 * self.resolution)
        img = self.importance()[:, ::-1].T  # field layout [ix, iy] -> image rows from the top
        task = Task("idf", regions=[RasterRegion(img)])
        p = self.starts if starts is None else np.asarray(starts, float).reshape(-1, 2)
        group = AgentGroup(positions=p, footprints=fp, max_speed=self.max_speed)
        return Scenario(self.grid, [group], [task], law=make_law(law) if isinstance(law, str)
                        else law, dt=self.dt, duration=duration,
                        name=f"gaussian-world-{len(p)}")  # fmt: skip


def coverage_control_world(
    robots: int = 32,
    seed: int = 0,
    *,
    size: int = 1024,
    features: int = 32,
    sigma: tuple[float, float] = (40.0, 50.0),
    peak: tuple[float, float] = (6.0, 10.0),
) -> GaussianWorld:
    """CoverageControl's default world (its ``Parameters()``), drawn from ``seed``: ``features``
    Gaussians with means uniform in the world, σ and peak uniform in their ranges, and
    ``robots`` starts uniform in the world."""
    if robots < 1 or features < 0 or size < 1:
        raise ValueError(f"need robots ≥ 1, features ≥ 0, size ≥ 1 (got {robots}, {features}, "
                         f"{size})")  # fmt: skip
    world, fleet = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    hi = size - _EDGE  # the robots' own stream: the same world for any number of robots
    means = world.uniform(_EDGE, hi, (features, 2))
    sigmas = world.uniform(*sigma, features)
    peaks = world.uniform(*peak, features)
    starts = fleet.uniform(_EDGE, hi, (robots, 2))
    return GaussianWorld(size, means, sigmas, peaks, starts)


__all__ = ["GaussianWorld", "coverage_control_world"]
