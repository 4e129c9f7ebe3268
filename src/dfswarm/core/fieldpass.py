"""The per-task pass over the grid: E, J, f′(E)σΔA and max(0, E)σΔA, tile by tile.

E = D* − D can only be positive where D* > 0 (every DF is ≥ 0): the penalty, its derivative
and the potential-field density are those of the *need cells* {D* > 0}, and 0 elsewhere.

The grid is cut into square tiles of :data:`TILE` cells. Each tile's share of J (and its count
of cells with ρ > 0) is kept, and J is the sum of the tiles' shares in tile order. So a pass
over only some tiles — those where D changed since the last pass (:mod:`.incremental`) —
gives the same bits as a pass over all of them, and neither depends on the number of threads
(each tile is one thread's).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import nb, njit_dual

_NO_SIGMA = np.zeros((0, 0))
# unsigned column indices: a signed one makes Numba check for negative indices, which keeps
# LLVM from running the stretch in SIMD lanes (see :mod:`.kernels`)
_U = nb.uint64
TILE = 16  # cells per side of a tile: small enough that a moving DF dirties few cells


class Tiles(NamedTuple):
    """The tile layout of a grid of ``shape`` cells: ``nt`` = (tiles along x, along y)."""

    size: int
    nt: tuple[int, int]

    @property
    def total(self) -> int:
        return self.nt[0] * self.nt[1]


def tiles_of(shape: tuple[int, int], size: int = TILE) -> Tiles:
    return Tiles(size, (-(-shape[0] // size), -(-shape[1] // size)))


@njit_dual(cache=True, nogil=True)
def tile_pass(mask, ts, dstar, D, E, sigma, power, area, W, rho, Jt, Pt):
    """Over the tiles ``mask`` marks: E = D* − D on every cell; on the need cells (D* > 0)
    W = f′(E)σΔA and ρ = max(0, E)σΔA (0 elsewhere); Jt[t] = Σ f(E)σΔA, Pt[t] = #{ρ > 0}.

    f(t) = max(0, t)^power; ``sigma`` of shape (0, 0) means σ = 1. In parallel over rows of
    tiles; a row of tiles is walked one grid row at a time (a tile's rows are far apart in
    memory), and each tile's share is the sum, in row order, of its rows' stretches.
    """
    nx, ny = D.shape
    ntx, nty = mask.shape
    weighted = sigma.shape[0] > 0
    for ti in nb.prange(ntx):
        acc = np.zeros(nty)
        cnt = np.zeros(nty, np.int64)
        for i in range(ti * ts, min(nx, (ti + 1) * ts)):
            for tj in range(nty):
                if mask[ti, tj]:
                    j0, j1 = tj * ts, min(ny, (tj + 1) * ts)
                    if power == 2.0:
                        J, n = _stretch2(i, j0, j1, dstar, D, E, sigma, weighted, area, W, rho)
                    else:
                        J, n = _stretch(i, j0, j1, dstar, D, E, sigma, weighted, power, area, W,
                                        rho)  # fmt: skip
                    acc[tj] += J
                    cnt[tj] += n
        for tj in range(nty):
            if mask[ti, tj]:
                Jt[ti * nty + tj] = acc[tj]
                Pt[ti * nty + tj] = cnt[tj]


@nb.njit(inline="always", cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})
def _stretch2(i, j0, j1, dstar, D, E, sigma, weighted, area, W, rho):
    """One row's stretch of a tile, f(t) = max(0, t)²: no branch, so it runs in SIMD lanes (the
    stretch's sum in lanes: its order is fixed by the tiles, not by what was recomputed)."""
    J = 0.0
    n = 0
    for j in range(j0, j1):
        e = dstar[i, _U(j)] - D[i, _U(j)]
        E[i, _U(j)] = e
        ep = e if (e > 0.0) & (dstar[i, _U(j)] > 0.0) else 0.0
        s = sigma[i, _U(j)] * area if weighted else area
        W[i, _U(j)] = 2.0 * ep * s
        r = ep * s
        rho[i, _U(j)] = r
        J += ep * ep * s
        n += r > 0.0
    return J, n


@nb.njit(inline="always", cache=True, nogil=True)
def _stretch(i, j0, j1, dstar, D, E, sigma, weighted, power, area, W, rho):
    """:func:`_stretch2` for any power (e^(p−1) per positive cell)."""
    J = 0.0
    n = 0
    for j in range(j0, j1):
        e = dstar[i, j] - D[i, j]
        E[i, j] = e
        if e > 0.0 and dstar[i, j] > 0.0:
            s = sigma[i, j] * area if weighted else area
            p = e ** (power - 1.0)
            J += p * e * s
            W[i, j] = power * p * s
            rho[i, j] = e * s
            n += rho[i, j] > 0.0
        else:
            W[i, j] = 0.0
            rho[i, j] = 0.0
    return J, n


class PassBuffers(NamedTuple):
    """One task's outputs: E, W, ρ (grid-shaped) and the tiles' shares of J and of ρ > 0."""

    E: np.ndarray
    W: np.ndarray
    rho: np.ndarray
    Jt: np.ndarray
    Pt: np.ndarray


def new_buffers(shape: tuple[int, int], tiles: Tiles) -> PassBuffers:
    z = np.zeros
    return PassBuffers(z(shape), z(shape), z(shape), z(tiles.total), z(tiles.total, np.int64))


def error_fields(
    dstar: np.ndarray,
    current: np.ndarray,
    sigma: np.ndarray | None,
    power: float,
    area: float,
    tiles: Tiles,
    out: PassBuffers | None = None,
    stale: np.ndarray | None = None,
    todo: np.ndarray | None = None,
) -> tuple[PassBuffers, float, int]:
    """(buffers, J, cells with ρ > 0) of one task.

        ``out`` reuses buffers (W and ρ must be zero off the need cells, and off ``stale``, the
        need cells of their previous use), which avoids allocating and faulting in fresh pages
        every step. ``todo``: the only tiles whose D changed since ``out`` was filled (booleans of
    shape ``tiles.nt``; None: all).
    """
    buf = new_buffers(dstar.shape, tiles) if out is None else out
    if stale is not None:
        buf.W.ravel()[stale] = 0.0
        buf.rho.ravel()[stale] = 0.0
    if todo is None:
        todo = np.ones(tiles.nt, dtype=np.bool_)
    s = _NO_SIGMA if sigma is None else np.ascontiguousarray(sigma, dtype=float)
    tile_pass(todo, tiles.size, dstar, current, buf.E, s, float(power), float(area), buf.W,
              buf.rho, buf.Jt, buf.Pt)  # fmt: skip
    return buf, float(buf.Jt.sum()), int(buf.Pt.sum())  # the methods: np.sum's sums, sooner
