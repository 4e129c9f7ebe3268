"""The potential-field integral (Eq. 15) for all agents at once, in O(G log G + N).

Eq. 15 is a correlation of ρ = max(0, E)·σ·ΔA with the fixed vector kernel
K(o) = γ_PF o/|o| / (γ_D + γ_PF² |o|²). Its near-singular part (K ~ 1/(γ_PF d) as d → 0, and
γ_D = 1e−6 barely tames it) cannot be sampled on grid nodes and interpolated, so the kernel is
split with a smooth partition of unity w(d) (1 inside r1, cosine taper to 0 at r2):

* far part K·(1 − w): smooth, so its field is computed on every node by one zero-padded FFT
  (no wrap-around) and interpolated bilinearly at the agents;
* near part K·w: summed directly over the few cells within r2 of each agent, at the agent's
  exact position (:func:`dfswarm.kernels.pf_near`).
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from . import kernels
from .grid import Grid

NEAR_CELLS = (3.0, 8.0)  # r1, r2 in cells


def near_radii(grid: Grid) -> tuple[float, float]:
    h = max(grid.dx, grid.dy)
    return NEAR_CELLS[0] * h, NEAR_CELLS[1] * h


def taper(d: np.ndarray, r1: float, r2: float) -> np.ndarray:
    """w(d): 1 for d ≤ r1, ½(1 + cos(π (d − r1)/(r2 − r1))) up to r2, 0 beyond."""
    t = np.clip((d - r1) / (r2 - r1), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * t))


class PotentialFFT:
    """Precomputed kernel spectra for one grid and one (γ_PF, γ_D)."""

    def __init__(self, grid: Grid, gamma_pf: float, gamma_d: float) -> None:
        self.grid = grid
        self.gamma_pf = float(gamma_pf)
        self.gamma_d = float(gamma_d)
        self.r1, self.r2 = near_radii(grid)
        nx, ny = grid.shape
        # kernel offsets −n … n on each axis; L ≥ 2n + 1 keeps nodes −1 … n free of wrap-around
        self.shape = (
            sfft.next_fast_len(2 * nx + 1, real=True),
            sfft.next_fast_len(2 * ny + 1, real=True),
        )
        ox = np.arange(-nx, nx + 1)[:, None] * grid.dx
        oy = np.arange(-ny, ny + 1)[None, :] * grid.dy
        d2 = ox * ox + oy * oy
        d = np.sqrt(d2)
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = np.where(
                d > 0, self.gamma_pf / (d * (self.gamma_d + self.gamma_pf**2 * d2)), 0.0
            )
        mag *= 1.0 - taper(d, self.r1, self.r2)
        # the field at node n is Σ_c ρ_c K(c − n) = −(ρ ∗ K)(n) since K is odd
        kern = np.stack([-mag * ox, -mag * oy]).astype(np.float32)
        self._spec = sfft.rfft2(kern, s=self.shape, axes=(1, 2), workers=1)

    def node_field(self, rho: np.ndarray) -> np.ndarray:
        """The far-part field on nodes −1 … n of each axis, shape (nx + 2, ny + 2, 2)."""
        nx, ny = self.grid.shape
        r = sfft.rfft2(rho.astype(np.float32), s=self.shape, workers=1)
        full = sfft.irfft2(self._spec * r[None], s=self.shape, axes=(1, 2), workers=1)
        return np.ascontiguousarray(
            np.moveaxis(full[:, nx - 1 : 2 * nx + 1, ny - 1 : 2 * ny + 1], 0, -1), dtype=float
        )

    def __call__(self, rho: np.ndarray, positions: np.ndarray) -> np.ndarray:
        g = self.grid
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        far = np.zeros((len(pos), 2))
        kernels.bilinear_sample(self.node_field(rho), *g.origin, g.dx, g.dy, pos, far)
        near = np.zeros((len(pos), 2))
        kernels.pf_near(
            pos, *g.origin, g.dx, g.dy, np.ascontiguousarray(rho, dtype=float),
            self.gamma_pf, self.gamma_d, self.r1, self.r2, near,
        )  # fmt: skip
        return far + near
