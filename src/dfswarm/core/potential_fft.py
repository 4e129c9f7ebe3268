"""The potential-field integral (Eq. 15) for all agents at once, in O(G log G + N).

Eq. 15 is a correlation of ρ = max(0, E)·σ·ΔA with the fixed vector kernel
K(o) = γ_PF o/|o| / (γ_D + γ_PF² |o|²). Its near-singular part (K ~ 1/(γ_PF d) as d → 0, and
γ_D = 1e−6 barely tames it) cannot be sampled on grid nodes and interpolated, so the kernel is
split with a smooth partition of unity w(d) (1 inside r1, a C² smoothstep to 0 at r2):

* far part K·(1 − w): smooth, so its field is computed on a grid of nodes by one zero-padded
  FFT (no wrap-around) and interpolated at the agents with a 4×4-point cubic stencil
  (bilinear interpolation would leave errors of ~1e−2 next to sharp error edges on coarse
  grids, cubic ~1e−4);
* near part K·w: summed directly over the cells within r2 of each agent, at the agent's
  exact position, in single precision (:func:`dfswarm.core.pf_kernels.pf_near`).

Two levels (``coarsen = c > 1``, the default c = 2): the far part is computed on nodes c
cells apart. ρ is spread onto them with the adjoint of cubic interpolation
(:func:`dfswarm.core.pf_kernels.anterpolate_cubic`, moments up to order 3 kept; a plain sum over
c × c blocks errs by ~1.5 % next to the sharp edges of truncated DFs), and the taper is moved
out to (r1, r2) = (2, 9)·c cells, where the far kernel is smoother on the coarse nodes than
the single-level one, (3, 8) cells, is on the cells. The FFTs get ~c² smaller, the near sum
~1.3·c² larger: with c = 2, 400² cells and 667 agents take 3.7 ms instead of 5.8 ms, 1024²
cells and 6,774 agents 34 ms instead of 49 ms. Against the direct sum the worst point found
(random missions on 36 × 16 to 242 × 161 cells, edges and corners, three gain pairs; the
bench's 400² and 1024² missions) is within 3.4e−3, the single-level path's within 9.6e−3
(1e−2 allowed). :meth:`PotentialFFT.cell_fields` of a two-level evaluation interpolates to
every cell centre (for inspection; the agents need only :meth:`PotentialFFT.node_fields`).

Single precision FFTs (rfft2 of ρ, two inverse transforms with the last pass pruned to the
rows needed) keep the far field accurate to ~1e−6 of its size and halve the work.
:func:`direct_is_cheaper` says which of the direct sum over the cells with ρ > 0 and this
evaluation costs less.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.fft as sfft

from . import pf_kernels as kernels
from .grid import Grid
from .jit import use_threads
from .pfkernel import pf_weight_masked, taper_weight

# what changed in a reused ρ since the engine's previous evaluation: (stamp, tiles, tile size)
Changed = tuple[int, "np.ndarray | None", int]

COARSEN = 2  # default coarsening of the far field's grid
COARSENINGS = (2, 4, 8)  # what :func:`best_coarsening` chooses from
MIN_COARSE_NODES = 32  # a coarser far field needs at least this many nodes per axis
NEAR_CELLS = (3.0, 8.0)  # r1, r2 in cells, single level
COARSE_NEAR_NODES = (2.0, 9.0)  # r1, r2 in coarse node spacings (c cells), two levels
# Costs on one core, measured with ``dfswarm bench`` (Xeon, AVX2 code from Numba/pocketfft):
DIRECT_PAIR_S = 1.3e-9  # one (agent, cell) pair of the direct sum (kernels.pf_direct)
FFT_POINT_S = 1.6e-10  # per point·log2(points) of one float32 transform of the padded size
NEAR_CELL_S = 1.2e-9  # one cell of the near part (kernels.pf_near: single precision, SIMD)
GRID_CELL_S = 1.5e-9  # per grid cell: conversion of ρ, products of spectra
ANTERP_CELL_S = 1.0e-9  # per fine cell: spreading ρ onto the coarse nodes (from scratch)
# The exact direct sum is kept up to this many times the FFT's estimated cost: it is exact, and
# with it the bundled missions, computed exactly before the FFT got 2-3× cheaper, still are
# (their results are unchanged: tests/test_regression.py).
EXACT_PREFERENCE = 2.0


def _coarsen(coarsen: int | None) -> int:
    c = COARSEN if coarsen is None else coarsen
    if int(c) != c or c < 1:
        raise ValueError(f"PotentialFFT: coarsen must be an integer ≥ 1, got {coarsen!r}")
    return int(c)


def near_radii(grid: Grid, coarsen: int = 1) -> tuple[float, float]:
    """(r1, r2) of the taper for the single-level (``coarsen=1``) or two-level evaluation."""
    h = max(grid.dx, grid.dy)
    if coarsen == 1:
        return NEAR_CELLS[0] * h, NEAR_CELLS[1] * h
    return COARSE_NEAR_NODES[0] * coarsen * h, COARSE_NEAR_NODES[1] * coarsen * h


def taper(d: np.ndarray, r1: float, r2: float) -> np.ndarray:
    """w(d): 1 for d ≤ r1, :func:`~dfswarm.core.pfkernel.taper_weight` of (d − r1)/(r2 − r1)
    up to r2, 0 beyond."""
    return taper_weight(np.clip((d - r1) / (r2 - r1), 0.0, 1.0))


def node_layout(n: int, coarsen: int) -> tuple[int, float]:
    """Nodes of one axis of the far field's grid: (count m, fractional node index of cell 0).

    Single level: the n cell centres. Two levels: node k sits at cell (k − 1)·c + (c − 1)/2
    (the centroid of the block of c cells that starts at cell (k − 1)·c); one node lies below
    the domain and enough above it that every point of [−½, n − ½] (cells) is between nodes.
    """
    if coarsen == 1:
        return n, 0.0
    f0 = 1.0 - (coarsen - 1) / (2.0 * coarsen)
    top = f0 + (n - 0.5) / coarsen  # the domain's upper edge
    return int(math.floor(top)) + 2, f0


def padded_shape(grid: Grid, coarsen: int = 1) -> tuple[int, int]:
    """The FFT size: fields are needed on the m nodes of each axis, whose offsets span
    −(m−1) … m−1, so L ≥ 2m − 1 avoids wrap-around (a fast length: 2047 → 2048)."""
    mx = node_layout(grid.nx, coarsen)[0]
    my = node_layout(grid.ny, coarsen)[0]
    return (
        sfft.next_fast_len(2 * mx - 1, real=True),
        sfft.next_fast_len(2 * my - 1, real=True),
    )


def fft_seconds(grid: Grid, n_agents: int, coarsen: int | None = None) -> float:
    """Estimated time of :class:`PotentialFFT` for ``n_agents`` points (one core)."""
    c = _coarsen(coarsen)
    lx, ly = padded_shape(grid, c)
    r2 = near_radii(grid, c)[1]
    near = n_agents * np.pi * (r2 / grid.dx) * (r2 / grid.dy)
    points = lx * ly
    spread = 0.0 if c == 1 else ANTERP_CELL_S * grid.nx * grid.ny
    return (
        3 * FFT_POINT_S * points * np.log2(points)
        + NEAR_CELL_S * near
        + GRID_CELL_S * points
        + spread
    )


def best_coarsening(grid: Grid, n_agents: int) -> int:
    """The coarsening of the far field's grid that costs least for ``n_agents`` points.

    Few agents on a large grid: the FFTs dominate and a coarser far field (c = 4, 8: 16, 64
    times fewer nodes) pays for a larger near disk (r2 = 9c cells) around each agent; many
    agents: the near sums dominate and c = 2 (the default) is cheapest. Each c keeps the
    kernel split at the same number of coarse nodes, so the accuracy is that of c = 2 on the
    scale of c cells (checked against the direct sum in the tests and by ``dfswarm bench``).
    """
    return _plan(grid, int(n_agents))[0]


@functools.lru_cache(maxsize=256)
def _plan(grid: Grid, n_agents: int) -> tuple[int, float]:
    """(best coarsening, its estimated seconds), cached: asked on every step."""
    best, cost = COARSEN, math.inf
    for c in COARSENINGS:
        if min(grid.nx, grid.ny) < MIN_COARSE_NODES * c and c != COARSEN:
            continue
        t = fft_seconds(grid, n_agents, c)
        if t < cost * (1.0 - 1e-9):
            best, cost = c, t
    return best, cost


def direct_is_cheaper(grid: Grid, n_agents: int, n_positive: int) -> bool:
    """Whether the direct sum over ``n_positive`` cells is worth it for ``n_agents`` points:
    it is exact, so it is kept unless the FFT (within 1e−2) costs less than 1/
    :data:`EXACT_PREFERENCE` of it."""
    fft = _plan(grid, int(n_agents))[1]
    return DIRECT_PAIR_S * n_agents * n_positive <= EXACT_PREFERENCE * fft


class PotentialFFT:
    """Precomputed kernel spectra for one grid, one (γ_PF, γ_D) and one coarsening.

    ``coarsen=1`` is the single-level evaluation: the far field on the cell centres; in the
    half cell between the outer centres and the domain's edge the cubic stencil extrapolates
    (the field is smooth on the scale of r1 = 3 cells, so that costs far less than the 1 %
    allowed). ``coarsen=c > 1`` (default :data:`COARSEN`): the far field on nodes c cells
    apart that cover the domain, see the module's notes.
    """

    def __init__(
        self, grid: Grid, gamma_pf: float, gamma_d: float, coarsen: int | None = None
    ) -> None:
        self.grid = grid
        self.gamma_pf = float(gamma_pf)
        self.gamma_d = float(gamma_d)
        self.coarsen = c = _coarsen(coarsen)
        self.r1, self.r2 = near_radii(grid, c)
        (mx, self._f0x), (my, self._f0y) = node_layout(grid.nx, c), node_layout(grid.ny, c)
        self.nodes = (mx, my)
        self.spacing = (c * grid.dx, c * grid.dy)
        # position of node 0: cell 0's centre minus its fractional node index
        self.node_origin = (
            grid.origin[0] - self._f0x * self.spacing[0],
            grid.origin[1] - self._f0y * self.spacing[1],
        )
        self.shape = padded_shape(grid, c)
        self.workers = 1  # threads of the FFTs (the engine sets its own)
        self.threads = 1  # threads of the compiled kernels, each call by its own work
        ox = np.arange(-(mx - 1), mx)[:, None] * self.spacing[0]
        oy = np.arange(-(my - 1), my)[None, :] * self.spacing[1]
        d2 = ox * ox + oy * oy
        mag = pf_weight_masked(1.0, d2, self.gamma_pf, self.gamma_d)
        mag *= 1.0 - taper(np.sqrt(d2), self.r1, self.r2)
        # the field at node m is Σ_c ρ_c K(c − m) = −(ρ ∗ K)(m) since K is odd
        kern = np.stack([-mag * ox, -mag * oy]).astype(np.float32)
        self._spec = sfft.rfft2(kern, s=self.shape, axes=(1, 2), workers=1)
        # the last spreading of each ρ array the engine reuses: (ρ, stamp, x pass, masses)
        self._spread: dict[int, tuple[np.ndarray, int, np.ndarray, np.ndarray]] = {}

    def node_masses(self, rho: np.ndarray, changed: Changed | None = None) -> np.ndarray:
        """ρ on the far field's nodes: ρ itself (single level) or spread onto the coarse nodes.

        ``changed`` = (stamp, tiles, tile size): ``rho`` is an array the engine reuses, as of
        its evaluation number ``stamp``, and differs from evaluation stamp − 1 only on the
        marked tiles (None: anywhere). The spreading of that earlier ρ, if kept, is then
        brought up to date on those tiles only — the same bits as spreading all of it.
        """
        if self.coarsen == 1:
            return np.asarray(rho, dtype=np.float32)
        rho = np.ascontiguousarray(rho, dtype=float)
        args = (self.coarsen, self._f0x, self._f0y)
        if changed is None:
            out = np.zeros(self.nodes)
            kernels.anterpolate_cubic(rho, *args, out)
            return out.astype(np.float32)
        stamp, mask, ts = changed
        kept = self._spread.get(id(rho))
        if kept is not None and kept[0] is rho and kept[1] == stamp:
            return kept[3].astype(np.float32)
        if kept is not None and kept[0] is rho and kept[1] == stamp - 1 and mask is not None:
            _, _, tmp, out = kept
            use_threads(self.threads, rho.size * np.count_nonzero(mask) / mask.size)
            kernels.anterpolate_tiles(rho, *args, mask, ts, tmp, out)
        else:
            tmp, out = np.zeros((self.nodes[0], rho.shape[1])), np.zeros(self.nodes)
            use_threads(self.threads, rho.size)
            kernels.anterpolate_cubic(rho, *args, out, tmp)
        if len(self._spread) > 8:  # one ρ per task of the engine; more: not the engine's
            self._spread.clear()
        self._spread[id(rho)] = (rho, stamp, tmp, out)
        return out.astype(np.float32)

    def node_fields(
        self, rho: np.ndarray, changed: Changed | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The far-part field (x and y components) on the far field's nodes, each
        :attr:`nodes` float32 (the cell centres when ``coarsen=1``).

        The forward transform skips the zero padding's rows (they transform to zeros), and
        only the rows of the correlation that are needed go through the last inverse pass.
        """
        mx, my = self.nodes
        lx, ly = self.shape
        w = self.workers
        half = sfft.rfft(self.node_masses(rho, changed), n=ly, axis=1, workers=w)
        r = sfft.fft(half, n=lx, axis=0, workers=w, overwrite_x=True)
        out = []
        prod = np.empty_like(r)
        for c in range(2):
            np.multiply(self._spec[c], r, out=prod)
            cols = sfft.ifft(prod, axis=0, workers=w, overwrite_x=True)
            rows = sfft.irfft(cols[mx - 1 : 2 * mx - 1], n=ly, axis=1, workers=w)
            out.append(rows[:, my - 1 : 2 * my - 1])
        return out[0], out[1]

    def far(self, rho: np.ndarray, positions: np.ndarray, changed: Changed | None = None):
        """The far part of Eq. 15 at points, (N, 2): the node fields, cubically interpolated."""
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        out = np.zeros((len(pos), 2))
        fx, fy = self.node_fields(rho, changed)
        kernels.cubic_sample_cells(fx, fy, *self.node_origin, *self.spacing, pos, out)
        return out

    def cell_fields(self, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The far-part field (x and y components) on the cell centres, each (nx, ny)."""
        if self.coarsen == 1:
            return self.node_fields(rho)
        X, Y = self.grid.mesh()
        f = self.far(rho, np.column_stack([X.ravel(), Y.ravel()]))
        return f[:, 0].reshape(self.grid.shape), f[:, 1].reshape(self.grid.shape)

    def node_field(self, rho: np.ndarray) -> np.ndarray:
        """The far-part field on nodes −1 … n of each axis, shape (nx + 2, ny + 2, 2): the cell
        centres, and one node beyond each edge extrapolated linearly."""
        fx, fy = self.cell_fields(rho)
        F = np.zeros((self.grid.nx + 2, self.grid.ny + 2, 2))
        F[1:-1, 1:-1, 0] = fx
        F[1:-1, 1:-1, 1] = fy
        for axis in (0, 1):
            if F.shape[axis] > 3:
                lo: list[int | slice] = [slice(None)] * 3
                for node, a, b in ((0, 1, 2), (-1, -2, -3)):
                    lo[axis] = node
                    ia, ib = list(lo), list(lo)
                    ia[axis], ib[axis] = a, b
                    F[tuple(lo)] = 2.0 * F[tuple(ia)] - F[tuple(ib)]
            else:  # a single cell on this axis: the field is constant along it
                lo = [slice(None), slice(None), slice(None)]
                for node in (0, -1):
                    lo[axis] = node
                    ia = list(lo)
                    ia[axis] = 1
                    F[tuple(lo)] = F[tuple(ia)]
        return F

    def __call__(
        self,
        rho: np.ndarray,
        positions: np.ndarray,
        changed: Changed | None = None,
        positive: tuple[np.ndarray, int] | None = None,
    ) -> np.ndarray:
        """Eq. 15 (without β) at points: far part + near part (see :meth:`node_masses` for
        ``changed``; ``positive``, the cells with ρ > 0 per tile, lets the near part skip the
        rows where there are none: :func:`dfswarm.core.pf_kernels.pf_near`)."""
        g = self.grid
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        far = self.far(rho, pos, changed)
        near = np.zeros((len(pos), 2))
        use_threads(self.threads, len(pos) * math.pi * (self.r2 / g.dx) * (self.r2 / g.dy))
        kernels.pf_near(
            pos, *g.origin, g.dx, g.dy, np.ascontiguousarray(rho, dtype=float),
            self.gamma_pf, self.gamma_d, self.r1, self.r2, near, positive,
        )  # fmt: skip
        return far + near
