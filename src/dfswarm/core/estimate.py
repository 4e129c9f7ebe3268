"""Per-agent estimates of the error field, as corrections of a shared field (Numba).

In decentralised execution agent i acts on its own estimate Ê_i = D* − D_i − Σ_j D_j(p̂_j)
over the agents it knows. Ê_i is never formed on the whole grid: it equals a *base* field B
(the true error E, or D*) plus a few signed DF *splats*:

* base E: + D_j(p_j) for every agent i does not know, + D_j(p_j) − D_j(p̂_j) for every agent
  it knows at a stale pose;
* base D*: − D_i(p_i) − D_j(p̂_j) for every agent it knows.

The caller picks, per agent, the base with fewer splats that matter. The local integrals (the
gradient law, C_i^R, ∫D_i) are then computed on the agent's window of B plus the splats
(:func:`local_corrected`), and the potential-field integral as the shared PF of max(0, B)
plus Σ_q K(q − p_i)·(max(0, Ê_i) − max(0, B))·σΔA over the cells the splats touch
(:func:`pf_correction`); both are exact, not approximations. The PF correction visits the
splats' union once when that is cheaper than footprint by footprint, in the same order, so
both ways give the same bits.

Footprints are passed as tables: ``kinds`` (F,), ``prms`` (F, P) padded, ``ras`` (F, m, n)
padded with each raster's shape in ``ras_shape`` (F, 2). A splat is a row of ``splats``:
(footprint index, x, y, heading, sign).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .footprints import GAUSSIAN, NO_KERNEL, kernel_code
from .kernels import (
    _JIT,
    _PAR,
    _add_row,
    _blocks,
    _chord,
    _gauss_lim,
    _local_gauss,
    _local_shape,
    _span,
    _turn,
    _value,
)

# agents per parallel block: each block zeroes its own scratch grids (nx × ny), so blocks are
# few and large
SCRATCH_BLOCKS = 128

# the serial compiled variants: callable from inside another compiled function (the
# Python-level kernels pick serial or parallel and cannot be called from compiled code)
_local_gauss_serial = _local_gauss.serial
_local_shape_serial = _local_shape.serial


@nb.njit(**_JIT)
def _gauss_rows(prm, px, py, sign, x0, y0, dx, dy, i0, i1, j0, j1, out):
    """out += sign·a·e^(−d²/σ²) over the cells of [i0, i1) × [j0, j1) with d² < lim: each row
    cut to its chord (the same cells as the cell-by-cell test), one multiply-add loop a row."""
    n = j1 - j0
    if n <= 0:
        return
    lim, inv = _gauss_lim(prm)
    oy2 = np.empty(n)
    ey = np.empty(n)
    for j in range(n):
        oy = y0 + (j0 + j) * dy - py
        oy2[j] = oy * oy
        ey[j] = math.exp(-oy * oy * inv)
    jc = (py - y0) / dy - j0
    for i in range(i0, i1):
        ox = x0 + i * dx - px
        ox2 = ox * ox
        ja, jb = _chord(ox2, oy2, lim, True, jc, 1.0 / dy)
        if jb > ja:
            _add_row(out, i, j0, ja, jb, sign * prm[0] * math.exp(-ox2 * inv), ey)


@nb.njit(**_JIT)
def _add_splat(kinds, prms, ras, ras_shape, sp, x0, y0, dx, dy, i0, i1, j0, j1, out):
    """out[i, j] += sign·D(q_ij) for the cells of [i0, i1) × [j0, j1) in the
    splat's support."""
    f = int(sp[0])
    kind = kinds[f]
    prm = prms[f]
    r = ras[f, : ras_shape[f, 0], : ras_shape[f, 1]]
    px, py, th, sign = sp[1], sp[2], sp[3], sp[4]
    supp = prm[3]
    c, s = _turn(kind, prm, th)
    a0, a1 = _span(px, supp, x0, dx, out.shape[0])
    b0, b1 = _span(py, supp, y0, dy, out.shape[1])
    ja, jb = max(b0, j0), min(b1, j1)
    if kind == GAUSSIAN:  # separable: a·e^(−ox²/σ²)·e^(−oy²/σ²) inside the cut d² < lim
        _gauss_rows(prm, px, py, sign, x0, y0, dx, dy, max(a0, i0), min(a1, i1), ja, jb, out)
        return
    for i in range(max(a0, i0), min(a1, i1)):
        ox = x0 + i * dx - px
        for j in range(ja, jb):
            v = _value(kind, prm, r, ox, y0 + j * dy - py, c, s)
            if v != 0.0:
                out[i, j] += sign * v


@_PAR
def local_corrected(
    own_kind, own_prm, own_ras, pos, th, ptr, splats, kinds, prms, ras, ras_shape,
    base, dstar, sigma, power, area, x0, y0, dx, dy, R, out,
):  # fmt: skip
    """:func:`kernels.local` for each agent a on its own estimate: the window (of reach
    max(support, R)) of ``base`` plus the splats ptr[a] … ptr[a+1]; W = f′(Ê)σΔA where
    D* > 0 (``sigma`` of size 0: σ = 1). Results go to out[a] (area factors by the caller).
    In parallel over blocks of agents, each with its own scratch grids."""
    nx, ny = base.shape
    reach = max(own_prm[3], R)
    weighted = sigma.size > 0
    nblk, bounds = _blocks(pos.shape[0], SCRATCH_BLOCKS)
    for blk in nb.prange(nblk):
        E = np.zeros((nx, ny))
        W = np.zeros((nx, ny))
        one = np.empty((1, 5))
        first = np.zeros(1, dtype=np.int64)  # the one agent of the one-agent calls below
        _local_block(own_kind, own_prm, own_ras, pos, th, ptr, splats, kinds, prms, ras,
                     ras_shape, base, dstar, sigma, weighted, power, area, x0, y0, dx, dy, R,
                     reach, out, E, W, one, first, bounds[blk], bounds[blk + 1])  # fmt: skip


@nb.njit(**_JIT)
def _local_block(own_kind, own_prm, own_ras, pos, th, ptr, splats, kinds, prms, ras, ras_shape,
                 base, dstar, sigma, weighted, power, area, x0, y0, dx, dy, R, reach, out, E, W,
                 one, first, a0, a1):  # fmt: skip
    """:func:`local_corrected` for agents a0 … a1 − 1 (E, W: zero scratch grids, left zero)."""
    nx, ny = base.shape
    for a in range(a0, a1):
        px, py = pos[a, 0], pos[a, 1]
        i0, i1 = _span(px, reach, x0, dx, nx)
        j0, j1 = _span(py, reach, y0, dy, ny)
        for i in range(i0, i1):
            for j in range(j0, j1):
                E[i, j] = base[i, j]
        for k in range(ptr[a], ptr[a + 1]):
            _add_splat(kinds, prms, ras, ras_shape, splats[k], x0, y0, dx, dy,
                       i0, i1, j0, j1, E)  # fmt: skip
        for i in range(i0, i1):
            for j in range(j0, j1):
                e = E[i, j]
                if e > 0.0 and dstar[i, j] > 0.0:
                    sw = (sigma[i, j] if weighted else 1.0) * area
                    W[i, j] = (2.0 * e if power == 2.0 else power * e ** (power - 1.0)) * sw
                else:
                    W[i, j] = 0.0
        if own_kind == GAUSSIAN:
            _local_gauss_serial(own_kind, own_prm, own_ras, pos[a : a + 1], th[a : a + 1],
                                x0, y0, dx, dy, W, E, R, one, first)  # fmt: skip
        else:
            _local_shape_serial(own_kind, own_prm, own_ras, pos[a : a + 1], th[a : a + 1],
                                x0, y0, dx, dy, W, E, R, one, first)  # fmt: skip
        for c in range(5):
            out[a, c] = one[0, c]
        for i in range(i0, i1):
            for j in range(j0, j1):
                E[i, j] = 0.0
                W[i, j] = 0.0


@_PAR
def pf_correction(
    pos, ptr, splats, kinds, prms, ras, ras_shape, base, true_error, dstar, sigma, area,
    x0, y0, dx, dy, gpf, gd, part, out,
):  # fmt: skip
    """out[a, 0:2] += Σ_q K(q − p_a)·(max(0, B + Δ_a) − max(0, B))·σΔA over the cells where
    D* > 0 that the splats of agent a touch (Δ_a: their sum); out[a, 2] += Σ_q over the same
    cells of |max(0, B + Δ_a) − max(0, E)| − |max(0, B) − max(0, E)| (the change of the
    estimate's L1 error, ``E`` the true error). In parallel over blocks of agents.

    ``part`` = (ρ², near, c, bx0, by0, bdx, bdy) splits the cells between two calls (the
    coarse corrections, :mod:`dfswarm.core.coarse`): a cell counts when its block (cell
    (i, j) is in block (i // c, j // c) of the grid (bx0, by0, bdx, bdy)) has its centre
    nearer than ρ to the agent (near = 1) or not (near = 0); ρ² = 0 (:data:`ALL_CELLS`):
    every cell, as the exact method."""
    nx, ny = base.shape
    weighted = sigma.size > 0
    nblk, bounds = _blocks(pos.shape[0], SCRATCH_BLOCKS)
    for blk in nb.prange(nblk):
        delta = np.zeros((nx, ny))
        owner = np.empty((nx, ny), dtype=np.int32)
        order = np.empty(nx * ny, dtype=np.int64)
        lo, hi = np.empty(nx, dtype=np.int64), np.empty(nx, dtype=np.int64)
        frag = np.empty(nx, dtype=np.bool_)
        _pf_block(pos, ptr, splats, kinds, prms, ras, ras_shape, base, true_error, dstar,
                  sigma, weighted, area, x0, y0, dx, dy, gpf, gd, gpf * gpf, part, out, delta,
                  owner, order, lo, hi, frag, bounds[blk], bounds[blk + 1])  # fmt: skip


@nb.njit(**_JIT)
def _pf_block(pos, ptr, splats, kinds, prms, ras, ras_shape, base, true_error, dstar, sigma,
              weighted, area, x0, y0, dx, dy, gpf, gd, g2, part, out, delta, owner, order, lo,
              hi, frag, a0, a1):  # fmt: skip
    """:func:`pf_correction` for agents a0 … a1 − 1 (``delta``: a zero scratch grid, left
    zero; ``owner``, ``order``, ``lo``, ``hi``, ``frag``: scratch)."""
    nx, ny = base.shape
    near = part[0] > 0.0 and part[1] > 0.0
    for a in range(a0, a1):
        px, py = pos[a, 0], pos[a, 1]
        if near:  # only the cells of the blocks near the agent: splat there alone
            reach = math.sqrt(part[0]) + 0.75 * (part[5] + part[6])  # (a block's half diagonal)
            ni0, ni1 = _span(px, reach, x0, dx, nx)
            nj0, nj1 = _span(py, reach, y0, dy, ny)
        # the splats' union, bounded by a box: visited once when it holds a quarter of the
        # cells of the splats' windows together or fewer (DFs piled up: sorting the union is
        # then cheaper than rescanning each window), else window by window (the same cells
        # in the same order either way)
        bi0, bi1, bj0, bj1, cells = nx, 0, ny, 0, 0
        for k in range(ptr[a], ptr[a + 1]):
            sp = splats[k]
            prm = prms[int(sp[0])]
            i0, i1 = _span(sp[1], prm[3], x0, dx, nx)
            j0, j1 = _span(sp[2], prm[3], y0, dy, ny)
            if near:
                i0, i1, j0, j1 = max(i0, ni0), min(i1, ni1), max(j0, nj0), min(j1, nj1)
            _add_splat(kinds, prms, ras, ras_shape, sp, x0, y0, dx, dy, i0, i1, j0, j1, delta)
            if i1 > i0 and j1 > j0:
                bi0, bi1, bj0, bj1 = min(bi0, i0), max(bi1, i1), min(bj0, j0), max(bj1, j1)
                cells += (i1 - i0) * (j1 - j0)
        ux = uy = l1 = 0.0
        if not near and bi1 > bi0 and 4 * (bi1 - bi0) * (bj1 - bj0) <= cells:
            ux, uy, l1 = _pf_union(ptr[a], ptr[a + 1], splats, prms, delta, owner, order, lo,
                                   hi, frag, base, true_error, dstar, sigma, weighted, area,
                                   x0, y0, dx, dy, px, py, gpf, gd, g2, part, bi0, bi1, bj0,
                                   bj1)  # fmt: skip
        else:
            for k in range(ptr[a], ptr[a + 1]):
                sp = splats[k]
                prm = prms[int(sp[0])]
                i0, i1 = _span(sp[1], prm[3], x0, dx, nx)
                j0, j1 = _span(sp[2], prm[3], y0, dy, ny)
                if near:
                    i0, i1, j0, j1 = max(i0, ni0), min(i1, ni1), max(j0, nj0), min(j1, nj1)
                ux, uy, l1 = _pf_cells(delta, base, true_error, dstar, sigma, weighted, area,
                                       x0, y0, dx, dy, px, py, gpf, gd, g2, part, i0, i1, j0,
                                       j1, ux, uy, l1)  # fmt: skip
        out[a, 0] += ux
        out[a, 1] += uy
        out[a, 2] += l1


@nb.njit(**_JIT)
def _pf_union(k0, k1, splats, prms, delta, owner, order, lo, hi, frag, base, true_error, dstar,
              sigma, weighted, area, x0, y0, dx, dy, px, py, gpf, gd, g2, part, bi0, bi1, bj0,
              bj1):  # fmt: skip
    """:func:`_pf_cells` over the splats' union (in the box [bi0, bi1) × [bj0, bj1)), in the
    order of the footprint-by-footprint pass — each cell under the first splat whose window
    holds it, in row order — so that the sums are the same to the bit: each cell gets the
    number of the first window that holds it (``owner``), and the touched cells are sorted by
    it (a counting sort: stable, so row order within a splat)."""
    nx, ny = delta.shape
    for i in range(bi0, bi1):
        lo[i], hi[i], frag[i] = 0, 0, False
        for j in range(bj0, bj1):
            owner[i, j] = -1
    # each row's cells already owned are kept as one interval [lo, hi) while they are one
    # (overlapping windows), so a window paints only its new cells; a row whose windows leave
    # a gap is tested cell by cell from then on
    for k in range(k0, k1):
        prm = prms[int(splats[k, 0])]
        i0, i1 = _span(splats[k, 1], prm[3], x0, dx, nx)
        j0, j1 = _span(splats[k, 2], prm[3], y0, dy, ny)
        if j1 <= j0:
            continue
        me = k - k0
        for i in range(i0, i1):
            if frag[i] or (hi[i] > lo[i] and (j1 < lo[i] or j0 > hi[i])):
                frag[i] = True
                for j in range(j0, j1):
                    if owner[i, j] < 0:
                        owner[i, j] = me
            elif hi[i] <= lo[i]:
                for j in range(j0, j1):
                    owner[i, j] = me
                lo[i], hi[i] = j0, j1
            else:
                for j in range(j0, lo[i]):
                    owner[i, j] = me
                for j in range(hi[i], j1):
                    owner[i, j] = me
                lo[i], hi[i] = min(lo[i], j0), max(hi[i], j1)
    start = np.zeros(k1 - k0 + 1, dtype=np.int64)
    for i in range(bi0, bi1):
        for j in range(bj0, bj1):
            if delta[i, j] != 0.0:
                start[owner[i, j] + 1] += 1
    for k in range(k1 - k0):
        start[k + 1] += start[k]
    for i in range(bi0, bi1):
        for j in range(bj0, bj1):
            if delta[i, j] != 0.0:
                o = owner[i, j]
                order[start[o]] = i * ny + j
                start[o] += 1
    ux = uy = l1 = 0.0
    for t in range(start[k1 - k0]):  # the total (the last entry is never advanced)
        i, j = order[t] // ny, order[t] % ny
        ux, uy, l1 = _pf_cells(delta, base, true_error, dstar, sigma, weighted, area, x0, y0,
                               dx, dy, px, py, gpf, gd, g2, part, i, i + 1, j, j + 1, ux, uy,
                               l1)  # fmt: skip
    return ux, uy, l1


@nb.njit(**_JIT)
def _pf_cells(delta, base, true_error, dstar, sigma, weighted, area, x0, y0, dx, dy, px, py,
              gpf, gd, g2, part, i0, i1, j0, j1, ux, uy, l1):  # fmt: skip
    """:func:`pf_correction`'s sums over the cells of [i0, i1) × [j0, j1) that the splats
    touched (delta ≠ 0), each reset to 0 as it is counted (so counted once); with ``part``,
    only those of its half."""
    split = part[0] > 0.0
    for i in range(i0, i1):
        for j in range(j0, j1):
            dl = delta[i, j]
            if dl == 0.0:
                continue
            delta[i, j] = 0.0
            if dstar[i, j] <= 0.0:
                continue
            if split and _is_near(part, i, j, px, py) != (part[1] > 0.0):
                continue
            b = base[i, j]
            est = max(0.0, b + dl)
            tru = max(0.0, true_error[i, j])
            l1 += abs(est - tru) - abs(max(0.0, b) - tru)
            d = (est - max(0.0, b)) * (sigma[i, j] if weighted else 1.0)
            ox = x0 + i * dx - px
            oy = y0 + j * dy - py
            d2 = ox * ox + oy * oy
            if d != 0.0 and d2 > 0.0:
                c = gpf * d * area / (math.sqrt(d2) * (gd + g2 * d2))
                ux += c * ox
                uy += c * oy
    return ux, uy, l1


@nb.njit(**_JIT)
def _is_near(part, i, j, px, py):
    """Whether cell (i, j)'s block has its centre nearer than ρ to (px, py) (see ``part``)."""
    c = int(part[2])
    bx = part[3] + (i // c) * part[5] - px
    by = part[4] + (j // c) * part[6] - py
    return bx * bx + by * by < part[0]


ALL_CELLS = np.zeros(7)  # pf_correction's ``part`` for the exact method: every cell


def footprint_tables(footprints, spacing: float):
    """(kinds, prms, ras, ras_shape) of resolved footprints, for the kernels above; ValueError
    for a footprint without a compiled kernel (these kernels splat every DF an agent knows)."""
    fps = [fp.resolve(spacing) for fp in footprints]
    for fp in fps:
        if kernel_code(fp) == NO_KERNEL:
            raise ValueError(no_kernel_message(fp))
    prm = [np.asarray(fp.params(spacing), dtype=float) for fp in fps]
    rs = [np.asarray(fp.raster_values(), dtype=float) for fp in fps]
    P = max(len(p) for p in prm)
    m = max(r.shape[0] for r in rs)
    n = max(r.shape[1] for r in rs)
    kinds = np.array([kernel_code(fp) for fp in fps], dtype=np.int64)
    prms = np.zeros((len(fps), P))
    ras = np.zeros((len(fps), m, n))
    shape = np.zeros((len(fps), 2), dtype=np.int64)
    for f, (p, r) in enumerate(zip(prm, rs, strict=True)):
        prms[f, : len(p)] = p
        ras[f, : r.shape[0], : r.shape[1]] = r
        shape[f] = r.shape
    return kinds, prms, ras, shape


def no_kernel_message(fp) -> str:
    return (
        f"footprint {type(fp).__name__} has no compiled kernel, and decentralised knowledge "
        "(communication.knowledge = 'neighbors' or 'gossip') computes every agent's estimate "
        "with the kernels: use gaussian, disk or raster footprints there, or global knowledge"
    )
