"""Splatting: Σ_i D_i on the grid (Eq. 4), in compiled kernels that touch only each agent's
window (see :mod:`dfswarm.core.kernels` for the window geometry they share).

:func:`splat` adds every agent of one footprint; :func:`splat_tiles` recomputes only the tiles of
the grid that an incremental evaluation marks (:mod:`dfswarm.core.incremental`), adding each
agent that reaches them in the same order and with the same operations as :func:`splat`, so
the cells it writes get the same bits.
"""

from __future__ import annotations

import math

import numpy as np

from .footprints import DISK, GAUSSIAN
from .jit import nb, parallel_now
from .kernels import (
    _JIT,
    _PAR,
    _U,
    _add_row,
    _cell,
    _chord,
    _chord_w,
    _flat_raster,
    _gauss_1d,
    _gauss_lim,
    _gauss_table,
    _offsets,
    _order,
    _raster_cols,
    _raster_row,
    _span,
    _turn,
    _width,
    _width_py,
)

BANDS_PER_THREAD = 2


def _band_rows(pos, supp, x0, dx, nx):
    """Row boundaries of the bands for parallel splatting: :data:`BANDS_PER_THREAD` bands per
    thread, each holding an equal share of the windows' rows (agents often crowd a part of Q:
    bands of equal height left one thread most of the work). Bands only share the work out;
    the result does not depend on them."""
    if not parallel_now() or len(pos) == 0:  # one thread: one band (the bands are only overhead)
        return np.array([0, nx], dtype=np.int64)
    nband = BANDS_PER_THREAD * nb.get_num_threads()
    fx = np.nan_to_num((pos[:, 0] - x0) / dx)
    r = supp / dx
    lo = np.clip(np.ceil(fx - r), 0, nx).astype(np.int64)
    hi = np.clip(np.floor(fx + r) + 1, 0, nx).astype(np.int64)
    cover = np.zeros(nx + 1)
    np.add.at(cover, lo, 1.0)
    np.add.at(cover, hi, -1.0)
    work = np.cumsum(np.cumsum(cover)[:nx] + 1e-3)  # windows per row (empty rows count a little)
    cuts = np.searchsorted(work, work[-1] * np.arange(1, nband) / nband)
    return np.unique(np.concatenate([[0], cuts, [nx]])).astype(np.int64)


def splat(kind, prm, ras, pos, th, x0, y0, dx, dy, out):
    """out += Σ_agents D_i on the grid (Eq. 4).

    In parallel over bands of grid rows: each band visits every agent whose window reaches it,
    in the same (spatial) order, and writes only its own rows, so each cell receives the same
    additions in the same order whatever the number of threads (and no two threads write one
    cell). A window's 1-D factors are computed over the whole window in every band it meets,
    exactly as a single pass would. Gaussians and the other shapes are separate kernels, so a
    run compiles only the shapes it uses.
    """
    order = _order(pos, x0, y0, dx, dy, max(_width_py(prm[3], dx), 16))
    if kind != GAUSSIAN:
        rows = _band_rows(pos, prm[3], x0, dx, out.shape[0])
        _splat_shape(kind, prm, ras, pos, th, x0, y0, dx, dy, out, order, rows)
    else:
        _gauss(prm, pos, x0, y0, dx, dy, out, order, np.zeros((0, 0), np.bool_), 1)


def _gauss(prm, pos, x0, y0, dx, dy, out, order, mask, ts):
    """Several threads: bands of rows; one: the bands are only overhead, so window by window
    (each cell gets the same additions in the same order either way)."""
    if parallel_now():
        rows = _band_rows(pos, prm[3], x0, dx, out.shape[0])
        _splat_gauss(prm, pos, x0, y0, dx, dy, out, order, mask, ts, rows)
    else:
        _splat_gauss_tiles(prm, pos, x0, y0, dx, dy, out, order, mask, ts)


@_PAR
def _splat_gauss(prm, pos, x0, y0, dx, dy, out, order, mask, ts, rows):
    nx, ny = out.shape
    supp = prm[3]
    m = _width(supp, dy)
    mx = _width(supp, dx)
    lim, inv = _gauss_lim(prm)
    Qx, Qy = _gauss_table(dx, inv, mx), _gauss_table(dy, inv, m)
    for band in nb.prange(rows.shape[0] - 1):
        r0, r1 = rows[band], rows[band + 1]
        oy, oy2, ey, csum = np.empty(m), np.empty(m), np.empty(m), np.empty(m + 1)
        ox_, ex, xsum, wr = np.empty(mx), np.empty(mx), np.empty(mx + 1), np.empty(mx)
        for t in range(order.shape[0]):
            a = order[t]
            px, py = pos[a, 0], pos[a, 1]
            i0, i1 = _span(px, supp, x0, dx, nx)
            b0, b1 = max(i0, r0), min(i1, r1)
            if b1 <= b0:
                continue
            if mask.shape[0] > 0:
                j0, j1 = _span(pos[a, 1], supp, y0, dy, ny)
                if j1 <= j0 or not _any(mask, b0 // ts, (b1 - 1) // ts, j0 // ts,
                                        (j1 - 1) // ts):  # fmt: skip
                    continue
            _gauss_agent(prm, lim, inv, Qx, Qy, px, py, x0, y0, dx, dy, i0, i1, b0, b1, out,
                         oy, oy2, ey, csum, ox_, ex, xsum, wr, mask, ts)  # fmt: skip


@nb.njit(**_JIT)
def _gauss_agent(prm, lim, inv, Qx, Qy, px, py, x0, y0, dx, dy, i0, i1, b0, b1, out,
                 oy, oy2, ey, csum, ox_, ex, xsum, wr, mask, ts):  # fmt: skip
    """Rows b0 … b1−1 of one Gaussian's window (rows i0 … i1−1): the 1-D factors over the whole
    window, then one multiply-add a row — only in the tiles ``mask`` marks, if it is not empty."""
    ny = out.shape[1]
    j0, j1 = _span(py, prm[3], y0, dy, ny)
    jc = _offsets(py, y0, dy, j0, j1, oy, oy2)
    sq = oy2[: j1 - j0]
    _gauss_1d(oy, j1 - j0, dy, inv, Qy, ey, csum)
    for i in range(i0, i1):
        ox_[i - i0] = x0 + i * dx - px
    _gauss_1d(ox_, i1 - i0, dx, inv, Qx, ex, xsum)
    ivy = 1.0 / dy
    for i in range(b0, b1):  # the rows' chord half-widths first, their square roots in SIMD
        rem = lim - ox_[i - i0] * ox_[i - i0]  # lanes
        wr[i - b0] = math.sqrt(rem) * ivy if rem >= 0.0 else -1.0
    for i in range(b0, b1):
        ox = x0 + i * dx - px
        ja, jb = _chord_w(ox * ox, sq, lim, True, jc, wr[i - b0])
        if jb <= ja:
            continue
        if mask.shape[0] == 0:
            _add_row(out, i, j0, ja, jb, prm[0] * ex[i - i0], ey)
            continue
        ti, j = i // ts, ja
        while j < jb:  # the row's runs of marked tiles, each written in one stretch
            end = min(jb, ((j0 + j) // ts + 1) * ts - j0)
            if not mask[ti, (j0 + j) // ts]:
                j = end
                continue
            while end < jb and mask[ti, (j0 + end) // ts]:
                end = min(jb, end + ts)
            _add_row(out, i, j0, j, end, prm[0] * ex[i - i0], ey)
            j = end


@_PAR
def _splat_shape(kind, prm, ras, pos, th, x0, y0, dx, dy, out, order, rows):
    """:func:`splat` for disks and rasters (the same bands)."""
    nx, ny = out.shape
    supp = prm[3]
    m = _width(supp, dy)
    ivy = 1.0 / dy
    for band in nb.prange(rows.shape[0] - 1):
        r0, r1 = rows[band], rows[band + 1]
        oy, oy2 = np.empty(m), np.empty(m)
        colb, colt = np.empty(m, np.int64), np.empty(m)
        rv, rdu = np.empty(ras.shape[1] + 3), np.empty(ras.shape[1] + 3)
        for t in range(order.shape[0]):
            a = order[t]
            px, py = pos[a, 0], pos[a, 1]
            b0, b1, j0, j1, jc = band_window(px, py, supp, x0, y0, dx, dy, nx, ny, r0, r1, oy,
                                             oy2)  # fmt: skip
            if b1 <= b0:
                continue
            sq = oy2[: j1 - j0]
            if kind == DISK:
                _disk_rows(prm, out, b0, b1, x0, dx, px, j0, jc, oy, sq, ivy)
            elif _flat_raster(kind, prm):
                lo, hi = _raster_cols(prm, oy, j1 - j0, colb, colt)
                for i in range(b0, b1):
                    ox = x0 + i * dx - px
                    ja, jb = _chord(ox * ox, sq, supp * supp, False, jc, ivy)
                    ja, jb = max(ja, lo), min(jb, hi)
                    if jb > ja and _raster_row(ras, prm, ox, rv, rdu):
                        for j in range(ja, jb):
                            k, tb = colb[j], colt[j]
                            out[i, _U(j0 + j)] += (1 - tb) * rv[k] + tb * rv[k + 1]
            else:
                c, s = _turn(kind, prm, th[a])
                for i in range(b0, b1):
                    ox = x0 + i * dx - px
                    ja, jb = _chord(ox * ox, sq, supp * supp, False, jc, ivy)
                    for j in range(ja, jb):
                        v, _, _, _ = _cell(kind, prm, ras, ox, oy[j], c, s)
                        out[i, j0 + j] += v


@nb.njit(inline="always", **_JIT)
def band_window(px, py, supp, x0, y0, dx, dy, nx, ny, r0, r1, oy, oy2):
    """(b0, b1, j0, j1, jc): the rows b0 … b1−1 of the window of support ``supp`` at (px, py)
    that lie in the band [r0, r1) (none if b1 ≤ b0; then the rest is not computed), its
    columns j0 … j1−1 with their offsets and squares in ``oy``, ``oy2`` and the point's
    position in them (:func:`dfswarm.core.kernels._offsets`)."""
    i0, i1 = _span(px, supp, x0, dx, nx)
    b0, b1 = max(i0, r0), min(i1, r1)
    if b1 <= b0:
        return b0, b1, 0, 0, 0.0
    j0, j1 = _span(py, supp, y0, dy, ny)
    return b0, b1, j0, j1, _offsets(py, y0, dy, j0, j1, oy, oy2)


@nb.njit(**_JIT)
def _disk_rows(prm, out, b0, b1, x0, dx, px, j0, jc, oy, sq, ivy):
    """Add a disk DF to rows b0 … b1−1 of its window: inside the ramp (d ≤ r − w/2) the value
    is exactly a, so only the two short stretches of the ramp evaluate :func:`_cell`; the
    cells and values are the cell-by-cell loop's."""
    a, r, w = prm[0], prm[1], prm[2]
    supp = prm[3]
    inner = (r - 0.5 * w) * (1.0 - 1e-9)  # margin: rounding never puts a ramp cell inside
    lim_in = inner * inner if inner > 0.0 else -1.0
    for i in range(b0, b1):
        ox = x0 + i * dx - px
        ox2 = ox * ox
        ja, jb = _chord(ox2, sq, supp * supp, False, jc, ivy)
        if jb <= ja:
            continue
        ka, kb = _chord(ox2, sq, lim_in, True, jc, ivy) if lim_in > 0.0 else (ja, ja)
        ka, kb = max(ka, ja), min(kb, jb)
        if kb <= ka:
            ka = kb = ja
        for j in range(ja, ka):
            v, _, _, _ = _cell(DISK, prm, out, ox, oy[j], 1.0, 0.0)
            out[i, j0 + j] += v
        _add_const(out, i, j0, ka, kb, a)
        for j in range(kb, jb):
            v, _, _, _ = _cell(DISK, prm, out, ox, oy[j], 1.0, 0.0)
            out[i, j0 + j] += v


@nb.njit(**_JIT)
def _add_const(out, i, j0, ja, jb, a):
    for j in range(ja, jb):
        out[i, _U(j0 + j)] += a


def splat_tiles(prm, pos, x0, y0, dx, dy, out, mask, ts):
    """out += Σ_agents D_i (a Gaussian footprint) on the cells of the tiles ``mask`` marks
    ((tiles along x, along y) booleans, tiles of ``ts`` cells), nowhere else; each cell gets
    its additions in :func:`splat`'s order."""
    order = _order(pos, x0, y0, dx, dy, max(_width_py(prm[3], dx), 16))
    _gauss(prm, pos, x0, y0, dx, dy, out, order, mask, ts)


@nb.njit(**_JIT)
def _splat_gauss_tiles(prm, pos, x0, y0, dx, dy, out, order, mask, ts):
    nx, ny = out.shape
    supp = prm[3]
    m = _width(supp, dy)
    mx = _width(supp, dx)
    lim, inv = _gauss_lim(prm)
    Qx, Qy = _gauss_table(dx, inv, mx), _gauss_table(dy, inv, m)
    oy, oy2, ey, csum = np.empty(m), np.empty(m), np.empty(m), np.empty(m + 1)
    ox_, ex, xsum, wr = np.empty(mx), np.empty(mx), np.empty(mx + 1), np.empty(mx)
    for t in range(order.shape[0]):
        a = order[t]
        px, py = pos[a, 0], pos[a, 1]
        i0, i1 = _span(px, supp, x0, dx, nx)
        j0, j1 = _span(py, supp, y0, dy, ny)
        if i1 <= i0 or j1 <= j0:
            continue
        if mask.shape[0] > 0 and not _any(mask, i0 // ts, (i1 - 1) // ts, j0 // ts,
                                          (j1 - 1) // ts):  # fmt: skip
            continue
        _gauss_agent(prm, lim, inv, Qx, Qy, px, py, x0, y0, dx, dy, i0, i1, i0, i1, out,
                     oy, oy2, ey, csum, ox_, ex, xsum, wr, mask, ts)  # fmt: skip


@nb.njit(**_JIT)
def _any(mask, a0, a1, b0, b1):
    for a in range(a0, a1 + 1):
        for b in range(b0, b1 + 1):
            if mask[a, b]:
                return True
    return False
