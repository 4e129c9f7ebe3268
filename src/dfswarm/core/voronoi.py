"""Voronoi cells on the grid: which agent is nearest to each cell, and per-cell-set integrals.

Used by Lloyd's algorithm (Cortés et al. 2004) and by the locational cost
H = Σ_i ∫_{V_i} ‖q − p_i‖² φ(q) dq. Two compiled passes over the grid:

* labelling, in parallel over bands of rows: the grid is cut into blocks of
  :data:`BLOCK` ² cells and each block into tiles of :data:`TILE` ² cells; a block keeps the
  agents that can be nearest to some point of it (:func:`_prune`: the others are farther from
  all of it than the farthest corner of the best one), a tile keeps those of its block's, and
  each cell takes the nearest of its tile's few. A tile inside one Voronoi cell keeps a single
  agent and is filled without a distance. O(G + blocks·N), against O(G·N) for brute force.
* masses, first moments and H_i, serially in row-major order: the same additions in the same
  order as NumPy's weighted ``bincount`` over the flat grid, so the same bits whatever the
  number of threads.

A cell's nearest agent is the one with the smallest ‖q − p‖² = (x − p_x)² + (y − p_y)²
computed in float64; on exact ties the lowest index wins (NumPy's ``argmin``). The labelling
is exact: the pruning keeps a margin of 10⁻⁹ relative, far above the rounding of these sums.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .grid import Grid
from .jit import nb, njit_dual

BLOCK = 64  # cells per side of a first-level block (pruned from all agents)
TILE = 8  # cells per side of a second-level tile (pruned from its block's agents)
_MARGIN = 1.0 + 1e-9  # pruning bound: ≫ the few-ulp error of a squared distance


class Cells(NamedTuple):
    """Per agent: mass M_i = ∫_{V_i} φ, centroid C_i (NaN where M_i = 0) and the cell's H_i."""

    label: np.ndarray  # (G,) nearest agent of each cell (flat, row-major (nx, ny))
    mass: np.ndarray  # (n,)
    centroid: np.ndarray  # (n, 2)
    cost: np.ndarray  # (n,) ∫_{V_i} ‖q − p_i‖² φ dq


@nb.njit(inline="always", cache=True, nogil=True)
def _prune(x0, x1, y0, y1, px, py, among, m, out):
    """Of the agents ``among[:m]`` (ascending), those that may be nearest to a point of the
    box [x0, x1] × [y0, y1], into ``out`` (ascending); returns how many.

    U = the smallest squared distance to the box's farthest corner over the agents: every point
    of the box has an agent within √U, so an agent whose squared distance to the box exceeds U
    (times the margin) is strictly farther, even after rounding, from every point of it."""
    best = np.inf
    for a in range(m):
        k = among[a]
        fx = max(abs(px[k] - x0), abs(px[k] - x1))
        fy = max(abs(py[k] - y0), abs(py[k] - y1))
        best = min(best, fx * fx + fy * fy)
    bound = best * _MARGIN
    c = 0
    for a in range(m):
        k = among[a]
        gx = max(x0 - px[k], 0.0, px[k] - x1)
        gy = max(y0 - py[k], 0.0, py[k] - y1)
        if gx * gx + gy * gy <= bound:
            out[c] = k
            c += 1
    return c


@njit_dual(cache=True, nogil=True)
def label_grid(xs, ys, px, py, label):
    """label[i, j] = the nearest agent to (xs[i], ys[j]) (lowest index on ties); in parallel
    over bands of :data:`BLOCK` rows, each cell written by one thread."""
    nx, ny, n = len(xs), len(ys), len(px)
    every = np.arange(n)
    for bi in nb.prange(-(-nx // BLOCK)):
        blk = np.empty(n, np.int64)
        cand = np.empty(n, np.int64)
        dx2 = np.empty(n)  # per candidate of the tile: (x − p_x)² of the row, and p_y
        cy = np.empty(n)
        i0, i1 = bi * BLOCK, min(nx, (bi + 1) * BLOCK)
        for bj in range(-(-ny // BLOCK)):
            j0, j1 = bj * BLOCK, min(ny, (bj + 1) * BLOCK)
            nb_ = _prune(xs[i0], xs[i1 - 1], ys[j0], ys[j1 - 1], px, py, every, n, blk)
            for ti in range(i0, i1, TILE):
                ti1 = min(i1, ti + TILE)
                for tj in range(j0, j1, TILE):
                    tj1 = min(j1, tj + TILE)
                    c = _prune(xs[ti], xs[ti1 - 1], ys[tj], ys[tj1 - 1], px, py, blk, nb_, cand)
                    if c == 1:
                        k = cand[0]
                        for i in range(ti, ti1):
                            for j in range(tj, tj1):
                                label[i, j] = k
                        continue
                    for a in range(c):
                        cy[a] = py[cand[a]]
                    for i in range(ti, ti1):
                        for a in range(c):
                            dx = xs[i] - px[cand[a]]
                            dx2[a] = dx * dx
                        for j in range(tj, tj1):
                            y = ys[j]
                            dy = y - cy[0]
                            b = dx2[0] + dy * dy
                            at = 0
                            for a in range(1, c):
                                dy = y - cy[a]
                                d = dx2[a] + dy * dy
                                if d < b:  # strict: the lower index keeps a tie
                                    b = d
                                    at = a
                            label[i, j] = cand[at]


@nb.njit(cache=True, nogil=True)
def cell_sums(xs, ys, phi, area, px, py, label, positive, mass, mx, my, cost):
    """Σ over the cells of each agent's cell of w = φ·ΔA, w·x, w·y and w·‖q − p‖², in
    row-major order (``bincount``'s); ``positive``: only the cells where φ > 0, else every
    cell where φ ≠ 0 (a zero weight adds nothing). A run of cells of one agent is summed in
    registers and stored when the agent changes: the same additions in the same order."""
    for i in range(len(xs)):
        x = xs[i]
        k = -1
        m = sx = sy = h = 0.0
        for j in range(len(ys)):
            v = phi[i, j]
            if (v > 0.0) if positive else (v != 0.0):
                kj = label[i, j]
                if kj != k:
                    if k >= 0:
                        mass[k], mx[k], my[k], cost[k] = m, sx, sy, h
                    k = kj
                    m, sx, sy, h = mass[k], mx[k], my[k], cost[k]
                w = v * area
                m += w
                sx += w * x
                sy += w * ys[j]
                dx = x - px[k]
                dy = ys[j] - py[k]
                h += w * (dx * dx + dy * dy)
        if k >= 0:
            mass[k], mx[k], my[k], cost[k] = m, sx, sy, h


@nb.njit(cache=True, nogil=True)
def _cell_means(xs, ys, label, n):
    """Per agent: the mean of its cells' centres (its grid cell's geometric centroid); runs
    of one agent summed in registers, as in :func:`cell_sums`."""
    cnt = np.zeros(n)
    sx = np.zeros(n)
    sy = np.zeros(n)
    for i in range(len(xs)):
        x = xs[i]
        k = label[i, 0]
        c, a, b = cnt[k], sx[k], sy[k]
        for j in range(len(ys)):
            kj = label[i, j]
            if kj != k:
                cnt[k], sx[k], sy[k] = c, a, b
                k = kj
                c, a, b = cnt[k], sx[k], sy[k]
            c += 1.0
            a += x
            b += ys[j]
        cnt[k], sx[k], sy[k] = c, a, b
    out = np.full((n, 2), np.nan)
    for k in range(n):
        if cnt[k] > 0:
            out[k, 0] = sx[k] / cnt[k]
            out[k, 1] = sy[k] / cnt[k]
    return out


def geometric_centroids(grid: Grid, label: np.ndarray, n: int) -> np.ndarray:
    """(n, 2): each agent's Voronoi cell's centroid ignoring φ (the mean of its grid cells'
    centres; NaN for an agent nearest to no cell), from :class:`Cells`' ``label``."""
    lab = np.ascontiguousarray(np.asarray(label, np.int64).reshape(grid.shape))
    return _cell_means(grid.xs, grid.ys, lab, int(n))


def nearest_labels(grid: Grid, positions: np.ndarray) -> np.ndarray:
    """Index of the nearest of ``positions`` (n ≥ 1, finite) for every cell centre, flat (G,)."""
    p = _checked(positions)
    label = np.empty(grid.shape, np.int64)
    label_grid(grid.xs, grid.ys, np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
               label)  # fmt: skip
    return label.ravel()


def voronoi_cells(
    grid: Grid, positions: np.ndarray, phi: np.ndarray, *, positive: bool = False
) -> Cells:
    """Masses, centroids and locational costs of the agents' Voronoi cells under density φ
    (grid-shaped), over every cell, or over the cells where φ > 0 with ``positive`` (Lloyd's
    cells: demand that is not there does not count)."""
    p = _checked(positions)
    n = len(p)
    px, py = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    xs, ys = grid.xs, grid.ys
    label = np.empty(grid.shape, np.int64)
    label_grid(xs, ys, px, py, label)
    sums = np.zeros((4, n))
    f = np.ascontiguousarray(np.asarray(phi, float).reshape(grid.shape))
    cell_sums(xs, ys, f, grid.cell_area, px, py, label, positive, *sums)
    mass, mx, my, cost = sums
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = np.where(mass[:, None] > 0, np.column_stack([mx, my]) / mass[:, None], np.nan)
    return Cells(label.ravel(), mass, centroid, cost)


def _checked(positions: np.ndarray) -> np.ndarray:
    p = np.asarray(positions, float).reshape(-1, 2)
    if len(p) == 0 or not np.isfinite(p).all():
        raise ValueError(f"Voronoi cells need at least one agent, all finite (got {len(p)})")
    return p


def locational_cost(grid: Grid, positions: np.ndarray, phi: np.ndarray) -> float:
    """H = Σ_i ∫_{V_i} ‖q − p_i‖² φ(q) dq (Cortés et al. 2004), on the grid."""
    p = np.asarray(positions, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return float("nan")
    return float(voronoi_cells(grid, p, phi).cost.sum())
