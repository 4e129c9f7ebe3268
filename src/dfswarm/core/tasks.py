"""Tasks: the desired task DF D*(q, t) (Eq. 5, 17), its penalty f (Eq. 7) and weight σ(q).

D* is the sum of every target term (a footprint placed at a target, Eq. 17) and every region
term (a disk, a polygon or a raster image with a level). Targets may move (constant velocity
or waypoints) and any term may appear or vanish at given times.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .footprints import Footprint
from .grid import Grid

INF = math.inf


@dataclass(frozen=True)
class Schedule:
    """When a term exists: from ``appear`` (inclusive) to ``vanish`` (exclusive)."""

    appear: float = -INF
    vanish: float = INF

    def active(self, t: float) -> bool:
        """Whether the term is present at time ``t`` (appear ≤ t < vanish)."""
        return self.appear <= t < self.vanish

    @property
    def changes(self) -> tuple[float, ...]:
        """The finite times at which the term appears or vanishes."""
        return tuple(x for x in (self.appear, self.vanish) if math.isfinite(x))


@dataclass(frozen=True, eq=False)
class Target:
    """A footprint placed at a target point (Eq. 17), possibly moving.

    ``velocity`` moves it at constant speed from ``position`` at t = 0; ``waypoints`` (rows of
    ``(t, x, y)``, times increasing) override both and are followed piecewise-linearly, held at
    the first and last point outside their time span.
    """

    footprint: Footprint
    position: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (0.0, 0.0)
    waypoints: np.ndarray | None = None
    heading: float = 0.0
    schedule: Schedule = field(default_factory=Schedule)

    def __post_init__(self) -> None:
        if self.waypoints is not None:
            w = np.asarray(self.waypoints, dtype=float)
            if w.ndim != 2 or w.shape[1] != 3 or len(w) < 1:
                raise ValueError("waypoints must be rows of (t, x, y)")
            if np.any(np.diff(w[:, 0]) <= 0):
                raise ValueError("waypoint times must increase")
            object.__setattr__(self, "waypoints", w)

    @property
    def moving(self) -> bool:
        """Whether the target moves (waypoints or a non-zero velocity)."""
        return self.waypoints is not None or any(v != 0.0 for v in self.velocity)

    def position_at(self, t: float) -> np.ndarray:
        """The target's position at time ``t``, (2,): interpolated waypoints or p₀ + v t."""
        if self.waypoints is not None:
            w = self.waypoints
            return np.array([np.interp(t, w[:, 0], w[:, 1]), np.interp(t, w[:, 0], w[:, 2])])
        return np.asarray(self.position, float) + t * np.asarray(self.velocity, float)


@dataclass(frozen=True, eq=False)
class DiskRegion:
    """``level`` on the cells whose centres lie in the disk."""

    center: tuple[float, float]
    radius: float
    level: float = 1.0
    schedule: Schedule = field(default_factory=Schedule)

    def values(self, grid: Grid) -> np.ndarray:
        """The region's D* term on every cell of ``grid``: ``level`` inside the disk, 0 outside."""
        X, Y = grid.mesh()
        inside = (X - self.center[0]) ** 2 + (Y - self.center[1]) ** 2 <= self.radius**2
        return self.level * inside


@dataclass(frozen=True, eq=False)
class PolygonRegion:
    """``level`` on the cells whose centres lie in the polygon (vertices in order)."""

    vertices: np.ndarray
    level: float = 1.0
    schedule: Schedule = field(default_factory=Schedule)

    def values(self, grid: Grid) -> np.ndarray:
        """The region's D* term on every cell of ``grid``: ``level`` inside the polygon, 0
        outside."""
        from matplotlib.path import Path

        X, Y = grid.mesh()
        pts = np.column_stack([X.ravel(), Y.ravel()])
        inside = Path(np.asarray(self.vertices, float)).contains_points(pts)
        return self.level * inside.reshape(grid.shape)


@dataclass(frozen=True, eq=False)
class RasterRegion:
    """A greyscale image stretched over ``bounds`` (default: the whole domain), times ``level``.

    The image is read as a picture of the domain seen from above: row 0 is the top (+y).
    """

    image: np.ndarray
    level: float = 1.0
    bounds: tuple[tuple[float, float], tuple[float, float]] | None = None
    schedule: Schedule = field(default_factory=Schedule)

    def __post_init__(self) -> None:
        # the region's own read-only copy: its values on a grid can then be kept
        img = np.array(self.image, dtype=float)
        img.flags.writeable = False
        object.__setattr__(self, "image", img)

    def values(self, grid: Grid) -> np.ndarray:
        """The region's D* term on every cell of ``grid``: the image, bilinearly interpolated
        over its bounds (the domain by default) and scaled by ``level``. Read-only, and kept
        for the last grid asked: every run of a mission over a large map needs them again
        (15 ms on 1024² cells, a tenth of a short run)."""
        kept = self.__dict__.get("_values")
        if kept is not None and kept[0] == grid:
            return kept[1]
        out = self._resample(grid)
        out.flags.writeable = False
        object.__setattr__(self, "_values", (grid, out))
        return out

    def _resample(self, grid: Grid) -> np.ndarray:
        img = np.asarray(self.image, float)[::-1, :].T  # to field layout [ix, iy]
        (x0, x1), (y0, y1) = self.bounds or grid.bounds
        m, n = img.shape
        xs = x0 + (np.arange(m) + 0.5) * (x1 - x0) / m
        ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
        if m < 2 or n < 2:  # SciPy's interpolator says what it needs
            from scipy.interpolate import RegularGridInterpolator

            interp = RegularGridInterpolator(  # a writeable copy: SciPy's compiled path
                (xs, ys), np.array(img), method="linear", bounds_error=False, fill_value=None
            )
            X, Y = grid.mesh()
            v = interp(np.column_stack([X.ravel(), Y.ravel()])).reshape(grid.shape)
        else:
            v = _bilinear(xs, ys, img, grid.xs, grid.ys)
        inside = ((grid.xs >= x0) & (grid.xs <= x1))[:, None] & ((grid.ys >= y0) & (grid.ys <= y1))
        return self.level * np.where(inside, np.clip(v, 0.0, None), 0.0)


def _bilinear(xs: np.ndarray, ys: np.ndarray, img: np.ndarray, qx: np.ndarray,
              qy: np.ndarray) -> np.ndarray:  # fmt: skip
    """``img`` on the lattice (xs, ys) bilinearly interpolated (extrapolated outside) at every
    (qx[i], qy[j]): SciPy's ``RegularGridInterpolator(method="linear", fill_value=None)`` on
    the mesh, bit for bit (the same index, distance and four-term sum per point, tested), but
    with each axis' index and distance found once rather than once per cell. On the image's
    own lattice every weight is exactly 0 or 1, so a finite image comes back as it is."""
    if np.array_equal(xs, qx) and np.array_equal(ys, qy) and np.isfinite(img).all():
        return img.copy()
    ix = np.clip(np.searchsorted(xs, qx) - 1, 0, len(xs) - 2)
    iy = np.clip(np.searchsorted(ys, qy) - 1, 0, len(ys) - 2)
    tx = ((qx - xs[ix]) / (xs[ix + 1] - xs[ix]))[:, None]
    ty = ((qy - ys[iy]) / (ys[iy + 1] - ys[iy]))[None, :]
    sx, sy = 1 - tx, 1 - ty
    lo, hi = img.take(ix, axis=0), img.take(ix + 1, axis=0)
    out = lo.take(iy, axis=1) * sx * sy
    out += lo.take(iy + 1, axis=1) * sx * ty
    out += hi.take(iy, axis=1) * tx * sy
    out += hi.take(iy + 1, axis=1) * tx * ty
    return out


Region = DiskRegion | PolygonRegion | RasterRegion


@dataclass(frozen=True)
class HingePenalty:
    """f(t) = max(0, t)^power (Eq. 7); power > 1 keeps f continuously differentiable."""

    power: float = 2.0

    def __post_init__(self) -> None:
        if not (self.power > 1.0 and math.isfinite(self.power)):
            raise ValueError(f"penalty power must be > 1 (got {self.power})")

    def value(self, e: np.ndarray) -> np.ndarray:
        """f(e) = max(0, e)^power, elementwise."""
        return np.maximum(e, 0.0) ** self.power

    def derivative(self, e: np.ndarray) -> np.ndarray:
        """f'(e) = power · max(0, e)^(power − 1), elementwise."""
        if self.power == 2.0:
            return 2.0 * np.maximum(e, 0.0)
        return self.power * np.maximum(e, 0.0) ** (self.power - 1.0)


Weighting = float | np.ndarray | Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class Task:
    """One task k: desired DF terms, penalty f_k, weighting σ_k(q) and weight w_k in J."""

    name: str = "task"
    targets: Sequence[Target] = ()
    regions: Sequence[Region] = ()
    weight: float = 1.0
    penalty: HingePenalty = field(default_factory=HingePenalty)
    sigma: Weighting = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "targets", tuple(self.targets))
        object.__setattr__(self, "regions", tuple(self.regions))
        if not (math.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"task weight must be >= 0 (got {self.weight})")

    @cached_property
    def is_static(self) -> bool:
        """True when D* never changes in time (computed once: the terms are immutable)."""
        terms = [*self.targets, *self.regions]
        return not any(t.moving for t in self.targets) and not any(
            x.schedule.changes for x in terms
        )

    def weighting(self, grid: Grid) -> np.ndarray | None:
        """σ_k on the grid, or None when it is 1 everywhere."""
        s = self.sigma
        if callable(s):
            X, Y = grid.mesh()
            s = np.broadcast_to(np.asarray(s(X, Y), float), grid.shape)
        if np.isscalar(s):
            v = float(s)  # type: ignore[arg-type]  # a scalar here
            return None if v == 1.0 else np.full(grid.shape, v)
        s = np.asarray(s, float)
        if s.shape != grid.shape:
            raise ValueError(f"sigma array must have the grid's shape {grid.shape}")
        return s


def target_positions(task: Task, t: float) -> np.ndarray:
    """Positions of the task's targets that exist at time t, shape (n, 2)."""
    pts = [tg.position_at(t) for tg in task.targets if tg.schedule.active(t)]
    return np.array(pts, float).reshape(-1, 2)
