"""Voronoi cells on the grid: which agent is nearest to each cell, and per-cell-set integrals.

Used by Lloyd's algorithm (Cortés et al. 2004) and by the locational cost
H = Σ_i ∫_{V_i} ‖q − p_i‖² φ(q) dq. Every cell centre is labelled with its nearest agent by a
k-d tree query (O(G log N)), and the masses, first moments and H of all cells are weighted
bincounts over the grid (O(G)), never a Python loop over agents.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .grid import Grid


class Cells(NamedTuple):
    """Per agent: mass M_i = ∫_{V_i} φ, centroid C_i (NaN where M_i = 0) and the cell's H_i."""

    label: np.ndarray  # (G,) nearest agent of each cell (flat, row-major (nx, ny))
    mass: np.ndarray  # (n,)
    centroid: np.ndarray  # (n, 2)
    cost: np.ndarray  # (n,) ∫_{V_i} ‖q − p_i‖² φ dq


def _centres(grid: Grid) -> np.ndarray:
    X, Y = grid.mesh()
    return np.column_stack([X.ravel(), Y.ravel()])


def nearest_labels(grid: Grid, positions: np.ndarray, centres: np.ndarray | None = None):
    """Index of the nearest of ``positions`` (n, 2) for every cell centre, flat (G,)."""
    from scipy.spatial import cKDTree

    c = _centres(grid) if centres is None else centres
    return cKDTree(np.asarray(positions, float).reshape(-1, 2)).query(c)[1]


def voronoi_cells(
    grid: Grid, positions: np.ndarray, phi: np.ndarray, centres: np.ndarray | None = None
) -> Cells:
    """Masses, centroids and locational costs of the agents' Voronoi cells under density φ."""
    p = np.asarray(positions, float).reshape(-1, 2)
    n = len(p)
    c = _centres(grid) if centres is None else centres
    w = np.asarray(phi, float).ravel() * grid.cell_area
    label = nearest_labels(grid, p, c)
    mass = np.bincount(label, weights=w, minlength=n)
    mx = np.bincount(label, weights=w * c[:, 0], minlength=n)
    my = np.bincount(label, weights=w * c[:, 1], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = np.where(mass[:, None] > 0, np.column_stack([mx, my]) / mass[:, None], np.nan)
    d2 = np.sum((c - p[label]) ** 2, axis=1)
    cost = np.bincount(label, weights=w * d2, minlength=n)
    return Cells(label, mass, centroid, cost)


def locational_cost(grid: Grid, positions: np.ndarray, phi: np.ndarray) -> float:
    """H = Σ_i ∫_{V_i} ‖q − p_i‖² φ(q) dq (Cortés et al. 2004), on the grid."""
    p = np.asarray(positions, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return float("nan")
    return float(voronoi_cells(grid, p, phi).cost.sum())
