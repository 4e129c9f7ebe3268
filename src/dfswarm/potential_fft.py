"""The potential-field integral (Eq. 15) for all agents at once, in O(G log G + N).

Eq. 15 is a correlation of ρ = max(0, E)·σ·ΔA with the fixed vector kernel
K(o) = γ_PF o/|o| / (γ_D + γ_PF² |o|²). Its near-singular part (K ~ 1/(γ_PF d) as d → 0, and
γ_D = 1e−6 barely tames it) cannot be sampled on grid nodes and interpolated, so the kernel is
split with a smooth partition of unity w(d) (1 inside r1, cosine taper to 0 at r2):

* far part K·(1 − w): smooth, so its field is computed on every cell centre by one
  zero-padded FFT (no wrap-around) and interpolated at the agents with a 4×4-point cubic
  stencil (bilinear interpolation would leave errors of ~1e−2 next to sharp error edges on
  coarse grids, cubic ~1e−4);
* near part K·w: summed directly over the few cells within r2 of each agent, at the agent's
  exact position (:func:`dfswarm.kernels.pf_near`).

Single precision FFTs (rfft2 of ρ, two inverse transforms with the last pass pruned to the
rows needed) keep the far field accurate to ~1e−6 of its size and halve the work.
:func:`direct_is_cheaper` says which of the direct sum over the cells with ρ > 0 and this
evaluation costs less.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from . import kernels
from .grid import Grid

NEAR_CELLS = (3.0, 8.0)  # r1, r2 in cells
# Costs on one core, measured with ``dfswarm bench`` (Xeon, AVX2 code from Numba/pocketfft):
DIRECT_PAIR_S = 1.3e-9  # one (agent, cell) pair of the direct sum (kernels.pf_direct)
FFT_POINT_S = 1.6e-10  # per point·log2(points) of one float32 transform of the padded size
NEAR_CELL_S = 4.0e-9  # one cell of the near part (kernels.pf_near)
GRID_CELL_S = 1.5e-9  # per grid cell: conversion of ρ, products of spectra


def near_radii(grid: Grid) -> tuple[float, float]:
    h = max(grid.dx, grid.dy)
    return NEAR_CELLS[0] * h, NEAR_CELLS[1] * h


def taper(d: np.ndarray, r1: float, r2: float) -> np.ndarray:
    """w(d): 1 for d ≤ r1, ½(1 + cos(π (d − r1)/(r2 − r1))) up to r2, 0 beyond."""
    t = np.clip((d - r1) / (r2 - r1), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * t))


def padded_shape(grid: Grid) -> tuple[int, int]:
    """The FFT size: fields are needed on the n cell centres of each axis, whose offsets span
    −(n−1) … n−1, so L ≥ 2n − 1 avoids wrap-around (a fast length: 2047 → 2048)."""
    return (
        sfft.next_fast_len(2 * grid.nx - 1, real=True),
        sfft.next_fast_len(2 * grid.ny - 1, real=True),
    )


def fft_seconds(grid: Grid, n_agents: int) -> float:
    """Estimated time of :class:`PotentialFFT` for ``n_agents`` points (one core)."""
    lx, ly = padded_shape(grid)
    r2 = near_radii(grid)[1]
    near = n_agents * np.pi * (r2 / grid.dx) * (r2 / grid.dy)
    points = lx * ly
    return 3 * FFT_POINT_S * points * np.log2(points) + NEAR_CELL_S * near + GRID_CELL_S * points


def direct_is_cheaper(grid: Grid, n_agents: int, n_positive: int) -> bool:
    """Whether the direct sum over ``n_positive`` cells beats the FFT for ``n_agents`` points."""
    return DIRECT_PAIR_S * n_agents * n_positive <= fft_seconds(grid, n_agents)


class PotentialFFT:
    """Precomputed kernel spectra for one grid and one (γ_PF, γ_D).

    The far field is computed on the cell centres and sampled bilinearly; in the half cell
    between the outer centres and the domain's edge it is extrapolated linearly (it is smooth
    on the scale of r1 = 3 cells, so that costs far less than the 1 % allowed). An FFT over
    nodes beyond the centres would need L ≥ 2n + 1, e.g. 2160 instead of 2048 for n = 1024.
    """

    def __init__(self, grid: Grid, gamma_pf: float, gamma_d: float) -> None:
        self.grid = grid
        self.gamma_pf = float(gamma_pf)
        self.gamma_d = float(gamma_d)
        self.r1, self.r2 = near_radii(grid)
        nx, ny = grid.shape
        self.shape = padded_shape(grid)
        ox = np.arange(-(nx - 1), nx)[:, None] * grid.dx
        oy = np.arange(-(ny - 1), ny)[None, :] * grid.dy
        d2 = ox * ox + oy * oy
        d = np.sqrt(d2)
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = np.where(d > 0, self.gamma_pf / (d * (self.gamma_d + self.gamma_pf**2 * d2)), 0.0)
        mag *= 1.0 - taper(d, self.r1, self.r2)
        # the field at centre m is Σ_c ρ_c K(c − m) = −(ρ ∗ K)(m) since K is odd
        kern = np.stack([-mag * ox, -mag * oy]).astype(np.float32)
        self._spec = sfft.rfft2(kern, s=self.shape, axes=(1, 2), workers=1)

    def cell_fields(self, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The far-part field (x and y components) on the cell centres, each (nx, ny) float32.

        Only the rows of the correlation that are needed go through the last inverse pass.
        """
        nx, ny = self.grid.shape
        ly = self.shape[1]
        r = sfft.rfft2(np.asarray(rho, dtype=np.float32), s=self.shape, workers=1)
        out = []
        prod = np.empty_like(r)
        for c in range(2):
            np.multiply(self._spec[c], r, out=prod)
            cols = sfft.ifft(prod, axis=0, workers=1, overwrite_x=True)
            rows = sfft.irfft(cols[nx - 1 : 2 * nx - 1], n=ly, axis=1, workers=1)
            out.append(rows[:, ny - 1 : 2 * ny - 1])
        return out[0], out[1]

    def node_field(self, rho: np.ndarray) -> np.ndarray:
        """The far-part field on nodes −1 … n of each axis, shape (nx + 2, ny + 2, 2): the cell
        centres, and one node beyond each edge extrapolated linearly."""
        fx, fy = self.cell_fields(rho)
        F = np.zeros((self.grid.nx + 2, self.grid.ny + 2, 2))
        F[1:-1, 1:-1, 0] = fx
        F[1:-1, 1:-1, 1] = fy
        for axis in (0, 1):
            if F.shape[axis] > 3:
                lo = [slice(None)] * 3
                for node, a, b in ((0, 1, 2), (-1, -2, -3)):
                    lo[axis] = node
                    ia, ib = list(lo), list(lo)
                    ia[axis], ib[axis] = a, b
                    F[tuple(lo)] = 2.0 * F[tuple(ia)] - F[tuple(ib)]
            else:  # a single cell on this axis: the field is constant along it
                lo = [slice(None)] * 3
                for node in (0, -1):
                    lo[axis] = node
                    ia = list(lo)
                    ia[axis] = 1
                    F[tuple(lo)] = F[tuple(ia)]
        return F

    def __call__(self, rho: np.ndarray, positions: np.ndarray) -> np.ndarray:
        g = self.grid
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        far = np.zeros((len(pos), 2))
        fx, fy = self.cell_fields(rho)
        kernels.cubic_sample_cells(fx, fy, *g.origin, g.dx, g.dy, pos, far)
        near = np.zeros((len(pos), 2))
        kernels.pf_near(
            pos, *g.origin, g.dx, g.dy, np.ascontiguousarray(rho, dtype=float),
            self.gamma_pf, self.gamma_d, self.r1, self.r2, near,
        )  # fmt: skip
        return far + near
