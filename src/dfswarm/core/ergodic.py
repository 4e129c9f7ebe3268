"""The cosine basis of spectral multiscale coverage (Mathew & Mezić 2011) on the grid's box.

f_k(x) = Π_d cos(k_d π (x_d − a_d) / L_d) / h_k, with h_k making ‖f_k‖_L2 = 1 on the box,
k = (k_1, k_2) ∈ {0..K−1}², Sobolev weights Λ_k = (1 + ‖k‖²)^(−3/2). The ergodic metric of
trajectories whose time-averaged coefficients are c_k against a density μ with coefficients μ_k
is Φ = Σ_k Λ_k (c_k − μ_k)². Everything is separable in x and y, so a density's coefficients
cost O(G·K) and the basis at n points O(n·K).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .grid import Grid


@dataclass(frozen=True, eq=False)
class CosineBasis:
    grid: Grid
    k: int = 10  # coefficients per axis

    def __post_init__(self) -> None:
        if int(self.k) != self.k or self.k < 1:
            raise ValueError(f"the number of coefficients must be an integer >= 1 (got {self.k})")

    @property
    def _box(self):
        (x0, x1), (y0, y1) = self.grid.bounds
        return np.array([x0, y0]), np.array([x1 - x0, y1 - y0])

    @cached_property
    def _norm(self) -> np.ndarray:
        """h_k: ∫ cos² over an axis is L (k = 0) or L/2 (k > 0)."""
        _, L = self._box
        ks = np.arange(self.k)
        hx = np.sqrt(np.where(ks == 0, L[0], L[0] / 2))
        hy = np.sqrt(np.where(ks == 0, L[1], L[1] / 2))
        return np.outer(hx, hy)

    @cached_property
    def weights(self) -> np.ndarray:
        """Λ_k = (1 + ‖k‖²)^(−3/2), (K, K)."""
        ks = np.arange(self.k)
        return (1.0 + ks[:, None] ** 2 + ks[None, :] ** 2) ** -1.5

    def _axis(self, x: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
        """cos and d/dx cos of every wave number at the coordinates x along axis d: (m, K)."""
        a, L = self._box
        w = np.arange(self.k) * np.pi / L[d]
        arg = np.outer(x - a[d], w)
        return np.cos(arg), -np.sin(arg) * w

    def coefficients(self, density: np.ndarray) -> np.ndarray:
        """μ_k = ∫ μ f_k dq of a density on the grid (normalised here to ∫μ = 1), (K, K)."""
        mu = np.asarray(density, float)
        total = mu.sum() * self.grid.cell_area
        if not total > 0:
            raise ValueError("the density has no mass")
        cx, _ = self._axis(self.grid.xs, 0)
        cy, _ = self._axis(self.grid.ys, 1)
        return (cx.T @ mu @ cy) * self.grid.cell_area / total / self._norm

    def at(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f_k and ∇f_k at each point: (n, K, K) and (n, K, K, 2)."""
        p = np.asarray(points, float).reshape(-1, 2)
        cx, dx = self._axis(p[:, 0], 0)
        cy, dy = self._axis(p[:, 1], 1)
        f = cx[:, :, None] * cy[:, None, :] / self._norm
        g = (
            np.stack([dx[:, :, None] * cy[:, None, :], cx[:, :, None] * dy[:, None, :]], axis=-1)
            / self._norm[..., None]
        )
        return f, g

    def metric(self, c: np.ndarray, mu: np.ndarray) -> float:
        """Φ = Σ_k Λ_k (c_k − μ_k)²."""
        return float(np.sum(self.weights * (c - mu) ** 2))
