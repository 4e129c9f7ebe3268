"""Keep-out zones: disks and simple polygons no agent may enter (pure geometry).

The safety filter (:mod:`dfswarm.sim.safety`) keeps agents out of a zone with one half-plane
per convex piece: a disk is its own piece, a polygon is cut into triangles (ear clipping).
For a point p outside a convex piece C with nearest point q ∈ C, the half-plane
{x : n · (x − q) ≥ 0}, n = (p − q)/|p − q|, holds no point of C's interior, so a step that
ends in it is outside C — exactly, not only to first order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class DiskZone:
    """A disk keep-out zone: no agent may enter the disk of ``radius`` around ``center``."""

    center: tuple[float, float]
    radius: float
    name: str = "disk"

    def __post_init__(self) -> None:
        if not (self.radius > 0 and np.isfinite(self.radius)):
            raise ValueError(f"radius must be > 0 (got {self.radius})")

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower-left, upper-right) corners of a box around the zone."""
        c = np.asarray(self.center, float)
        return c - self.radius, c + self.radius

    def contains(self, p: np.ndarray) -> np.ndarray:
        """(n,) True where a point lies strictly inside the zone."""
        d = np.asarray(p, float).reshape(-1, 2) - np.asarray(self.center)
        return np.hypot(d[:, 0], d[:, 1]) < self.radius

    def nearest(self, p: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per convex piece: (signed distance (n,), outward unit normal (n, 2)) of every point."""
        d = np.asarray(p, float).reshape(-1, 2) - np.asarray(self.center)
        r = np.hypot(d[:, 0], d[:, 1])
        n = d / np.where(r > 0, r, 1.0)[:, None]
        n[r == 0] = (1.0, 0.0)
        return [(r - self.radius, n)]


@dataclass(frozen=True)
class PolygonZone:
    """A simple polygon (its edges may not cross; either orientation)."""

    vertices: np.ndarray
    name: str = "polygon"
    triangles: np.ndarray = field(init=False, repr=False)  # (T, 3, 2)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, float).reshape(-1, 2)
        if len(v) < 3:
            raise ValueError("a polygon needs at least 3 vertices")
        cross = self_intersection(v)
        if cross is not None:
            i, j = cross
            raise ValueError(f"the polygon intersects itself (edges {i} and {j} cross)")
        if abs(_area2(v)) <= 1e-12:
            raise ValueError("the polygon has no area")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "triangles", triangulate(v))

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The polygon's bounding box ``(lower-left, upper-right)``."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def contains(self, p: np.ndarray) -> np.ndarray:
        """Whether each point of ``p`` ((m, 2) or (2,)) lies strictly inside the polygon, (m,)."""
        p = np.asarray(p, float).reshape(-1, 2)
        inside = np.zeros(len(p), dtype=bool)
        for dist, _ in self.nearest(p):
            inside |= dist < 0
        return inside

    def nearest(self, p: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per triangle: distance from each point to it (negative inside: minus the distance
        to its boundary) and the unit normal pointing from the triangle to the point."""
        p = np.asarray(p, float).reshape(-1, 2)
        return [_triangle_nearest(t, p) for t in self.triangles]


def _area2(v: np.ndarray) -> float:
    """Twice the signed area (> 0 counter-clockwise)."""
    x, y = v[:, 0], v[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_cross(a, b, c, d) -> bool:
    """Closed segments ab and cd share a point."""
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return True

    def on(p, q, r) -> bool:  # r on segment pq (collinear)
        return (
            abs(_cross(p, q, r)) <= 1e-12
            and min(p[0], q[0]) - 1e-12 <= r[0] <= max(p[0], q[0]) + 1e-12
            and min(p[1], q[1]) - 1e-12 <= r[1] <= max(p[1], q[1]) + 1e-12
        )

    return on(c, d, a) or on(c, d, b) or on(a, b, c) or on(a, b, d)


def self_intersection(v: np.ndarray) -> tuple[int, int] | None:
    """The first pair of edges (edge i joins vertex i to i+1) that cross or touch, other than
    neighbours sharing their common vertex; None for a simple polygon."""
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                c = v[(j + 1) % n] if j == i + 1 else v[j]
                # neighbours: only folding back onto each other counts
                shared = b if j == i + 1 else a
                other = a if j == i + 1 else b
                folds = np.dot(other - shared, c - shared) > 0
                if abs(_cross(shared, other, c)) <= 1e-12 and folds:
                    return (i, j)
                continue
            if _segments_cross(a, b, v[j], v[(j + 1) % n]):
                return (i, j)
    return None


def triangulate(v: np.ndarray) -> np.ndarray:
    """Ear clipping of a simple polygon: (n − 2, 3, 2) counter-clockwise triangles."""
    pts = v if _area2(v) > 0 else v[::-1]
    idx = list(range(len(pts)))
    tris = []
    while len(idx) > 3:
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if _cross(a, b, c) <= 1e-14:
                continue  # reflex or flat corner: not an ear
            others = [pts[m] for m in idx if m not in (i0, i1, i2)]
            if any(_cross(a, b, q) >= 0 and _cross(b, c, q) >= 0 and _cross(c, a, q) >= 0
                   for q in others):  # fmt: skip
                continue
            tris.append((a, b, c))
            del idx[k]
            break
        else:  # numerically degenerate remainder: fan it
            break
    if len(idx) >= 3:
        tris += [(pts[idx[0]], pts[idx[m]], pts[idx[m + 1]]) for m in range(1, len(idx) - 1)]
    return np.array(tris, float)


def _triangle_nearest(t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    best = np.full(len(p), np.inf)
    normal = np.zeros((len(p), 2))
    inside = np.ones(len(p), dtype=bool)
    for k in range(3):
        a, b = t[k], t[(k + 1) % 3]
        e = b - a
        s = np.clip(((p - a) @ e) / (e @ e), 0.0, 1.0)
        q = a + s[:, None] * e
        d = p - q
        r = np.hypot(d[:, 0], d[:, 1])
        closer = r < best
        best = np.where(closer, r, best)
        # counter-clockwise: the outward normal of edge ab is (e_y, −e_x)
        out = np.array([e[1], -e[0]]) / np.hypot(*e)
        nk = np.where(r[:, None] > 1e-12, d / np.where(r > 1e-12, r, 1.0)[:, None], out)
        normal = np.where(closer[:, None], nk, normal)
        inside &= (p - a) @ out < 0
    normal[inside] = -normal[inside]  # inside: the normal of the nearest edge, outward
    return np.where(inside, -best, best), normal
