"""Compiled kernels of the potential-field integral (Eq. 15): the direct sum, the near part of
the split kernel, and the far field's cubic interpolation and spreading (see
:mod:`dfswarm.core.potential_fft`). They share the window geometry of
:mod:`dfswarm.core.kernels` and the one definition of the kernel, :mod:`dfswarm.core.pfkernel`.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import nb
from .kernels import (
    _JIT,
    _PAR,
    _SUM,
    _U,
    _blocks,
    _chord_w,
    _offsets,
    _order,
    _span,
    _width,
    _width_py,
)
from .pfkernel import pf_weight

# The Eq. 15 kernel and the near part's taper (one definition each, :mod:`dfswarm.core.pfkernel`),
# inlined where they are used.
_pf_weight = nb.njit(inline="always", **_JIT)(pf_weight)


@nb.njit(**_SUM)
def _pf_sum(px, py, qx, qy, rho, gpf, gd):
    """Σ_q K(q − p) ρ_q over a list of cells; a cell at the point itself adds nothing."""
    ux = uy = 0.0
    for c in range(qx.shape[0]):
        ox = qx[c] - px
        oy = qy[c] - py
        d2 = ox * ox + oy * oy
        k = _pf_weight(rho[c], d2, gpf, gd) if d2 > 0.0 else 0.0
        ux += k * ox
        uy += k * oy
    return ux, uy


@_PAR
def pf_direct(pos, qx, qy, rho, gpf, gd, out):
    """Eq. 15 summed directly: out_i = Σ_q γ_PF (q − p_i)/d · ρ_q / (γ_D + γ_PF² d²).
    In parallel over agents (each sum is one agent's: independent of the thread count)."""
    for a in nb.prange(pos.shape[0]):
        out[a, 0], out[a, 1] = _pf_sum(pos[a, 0], pos[a, 1], qx, qy, rho, gpf, gd)


@nb.njit(**_JIT)
def positive_cells(cells, rho, X, Y):
    """(x, y, ρ) of the cells among ``cells`` (flat indices) where ρ > 0, in their order: the
    direct sum's input, gathered in two passes (count, fill) instead of NumPy's masks."""
    n = 0
    for t in range(cells.shape[0]):
        n += rho[cells[t]] > 0.0
    return gather_positive(cells, rho, X, Y, n)


@nb.njit(**_JIT)
def gather_positive(cells, rho, X, Y, n):
    """:func:`positive_cells` when their number ``n`` is known (the error pass counts them):
    the fill pass alone."""
    qx, qy, q = np.empty(n), np.empty(n), np.empty(n)
    k = 0
    for t in range(cells.shape[0]):
        c = cells[t]
        if rho[c] > 0.0:
            if k == n:  # a wrong count must not write past the arrays
                raise ValueError("gather_positive: more cells with rho > 0 than counted")
            qx[k], qy[k], q[k] = X[c], Y[c], rho[c]
            k += 1
    if k != n:
        raise ValueError("gather_positive: fewer cells with rho > 0 than counted")
    return qx, qy, q


_NO_COUNTS = np.zeros((0, 0), dtype=np.int64)


def pf_near(pos, x0, y0, dx, dy, rho, gpf, gd, r1, r2, out, positive=None):
    """The near part of Eq. 15, K·w(d), summed directly over cells within r2 of each agent.

    w = 1 for d ≤ r1, a smoothstep to 0 at r2. The far part K·(1 − w) is smooth and is
    evaluated for all agents at once by FFT (see :mod:`dfswarm.potential_fft`). In parallel
    over blocks of agents.

    ``positive`` = (counts, tile size): the number of cells with ρ > 0 in each tile of the
    grid ((tiles along x, along y), as the error pass counts them). A row of a window whose
    tiles hold none is skipped: its terms are all 0, so the sums are the same bits. An agent
    in potential-field mode is one with little error near it, so most of its rows are.
    """
    counts, ts = (_NO_COUNTS, 1) if positive is None else positive
    order = _order(pos, x0, y0, dx, dy, max(_width_py(r2, dy), 16))
    _pf_near(pos, x0, y0, dx, dy, rho, gpf, gd, r1, r2, out, order, counts, ts)


@_PAR
def _pf_near(pos, x0, y0, dx, dy, rho, gpf, gd, r1, r2, out, order, counts, ts):
    m = _width(r2, dy)
    nblk, bounds = _blocks(order.shape[0], 32)
    for blk in nb.prange(nblk):
        oy, oy2 = np.empty(m), np.empty(m)
        oyf, oy2f = np.empty(m, np.float32), np.empty(m, np.float32)
        wr = np.empty(_width(r2, dx))
        for t in range(bounds[blk], bounds[blk + 1]):
            a = order[t]
            out[a, 0], out[a, 1] = _near_agent(pos[a, 0], pos[a, 1], x0, y0, dx, dy, rho, gpf,
                                               gd, r1, r2, oy, oy2, oyf, oy2f, wr, counts,
                                               ts)  # fmt: skip


@nb.njit(**_JIT)
def _none_positive(counts, ti, tj0, tj1):
    """Whether tiles (ti, tj0 … tj1) hold no cell with ρ > 0."""
    for tj in range(tj0, tj1 + 1):
        if counts[ti, tj] != 0:
            return False
    return True


@nb.njit(**_JIT)
def _near_agent(px, py, x0, y0, dx, dy, rho, gpf, gd, r1, r2, oy, oy2, oyf, oy2f, wr, counts,
                ts):  # fmt: skip
    nx, ny = rho.shape
    skip = counts.shape[0] > 0
    lim = r2 * r2
    ivy = 1.0 / dy
    i0, i1 = _span(px, r2, x0, dx, nx)
    j0, j1 = _span(py, r2, y0, dy, ny)
    jc = _offsets(py, y0, dy, j0, j1, oy, oy2)
    sq = oy2[: j1 - j0]
    for j in range(j1 - j0):
        oyf[j] = np.float32(oy[j])
        oy2f[j] = np.float32(oy2[j])
    g, gdd, g2 = np.float32(gpf), np.float32(gd), np.float32(gpf * gpf)
    r1f, iw = np.float32(r1), np.float32(1.0 / (r2 - r1))
    for i in range(i0, i1):  # the rows' chord half-widths first (square roots in SIMD lanes)
        ox = x0 + i * dx - px
        rem = lim - ox * ox
        wr[i - i0] = math.sqrt(rem) * ivy if rem >= 0.0 else -1.0
    ux = uy = 0.0
    for i in range(i0, i1):
        ox = x0 + i * dx - px
        ox2 = ox * ox
        ja, jb = _chord_w(ox2, sq, lim, True, jc, wr[i - i0])
        # ρ = 0 on the whole chord: its terms are ±0 and ux, uy (from +0) would not change
        if jb <= ja or (skip and _none_positive(counts, i // ts, (j0 + ja) // ts,
                                                (j0 + jb - 1) // ts)):  # fmt: skip
            continue
        a, b = _near_row(rho, i, j0, ja, jb, np.float32(ox), np.float32(ox2), oyf, oy2f, g, gdd,
                         g2, r1f, iw)  # fmt: skip
        ux += a
        uy += b
    return ux, uy


@nb.njit(**_SUM)
def _near_row(rho, i, j0, ja, jb, ox, ox2, oy, oy2, g, gd, g2, r1, inv_w):
    """One row's chord of the near sum, without branches, in single precision (8 SIMD lanes;
    the near part's terms are summed to ~1e−6 of their size, far below the 1e−2 allowed): the
    cell at the agent itself has o = 0 and adds 0 (its d is floored to keep the weight finite)."""
    ux = np.float32(0.0)
    uy = np.float32(0.0)
    one, zero, tiny = np.float32(1.0), np.float32(0.0), np.float32(1e-30)
    for j in range(ja, jb):
        q = np.float32(rho[i, _U(j0 + j)])
        d2 = ox2 + oy2[_U(j)]
        d = np.sqrt(max(d2, tiny))
        w = _taper_weight32(min(max((d - r1) * inv_w, zero), one))
        k = w * g * q / (d * (gd + g2 * d2))
        ux += k * ox
        uy += k * oy[_U(j)]
    return ux, uy


@nb.njit(inline="always", **_JIT)
def _taper_weight32(t):
    """:func:`dfswarm.core.pfkernel.taper_weight` in single precision (its float64 literals
    would promote the lanes to double; a test checks the two agree)."""
    return np.float32(1.0) - t * t * t * (
        np.float32(10.0) - t * (np.float32(15.0) - np.float32(6.0) * t)
    )


@nb.njit(**_JIT)
def bilinear_sample(F, x0, y0, dx, dy, pos, out):
    """Sample a node field F (nodes −1 … n, i.e. F[i + 1] is cell i) at points, bilinearly."""
    mx, my = F.shape[0], F.shape[1]
    for a in range(pos.shape[0]):
        fx = (pos[a, 0] - x0) / dx + 1.0
        fy = (pos[a, 1] - y0) / dy + 1.0
        i = min(max(int(math.floor(fx)), 0), mx - 2)
        j = min(max(int(math.floor(fy)), 0), my - 2)
        tx = fx - i
        ty = fy - j
        for c in range(F.shape[2]):
            out[a, c] = (
                (1 - tx) * (1 - ty) * F[i, j, c]
                + tx * (1 - ty) * F[i + 1, j, c]
                + (1 - tx) * ty * F[i, j + 1, c]
                + tx * ty * F[i + 1, j + 1, c]
            )


@nb.njit(**_JIT)
def _lagrange(f, n, w):
    """Start s and weights w[0:m] of the m = min(4, n)-point Lagrange stencil at the
    fractional index f (cells s … s+m−1, as centred on f as the n cells allow)."""
    m = min(4, n)
    s = min(max(int(math.floor(f)) - (m - 1) // 2, 0), n - m)
    x = f - s
    for a in range(m):
        v = 1.0
        for b in range(m):
            if b != a:
                v *= (x - b) / (a - b)
        w[a] = v
    return s, m


@nb.njit(**_JIT)
def cubic_sample_cells(Fx, Fy, x0, y0, dx, dy, pos, out):
    """Sample two cell-centre fields (n_x, n_y) at points with 4×4-point Lagrange (cubic)
    interpolation; in the half cell beyond the outer centres the end stencil extrapolates.

    The far field of Eq. 15 is smooth on the scale of a few cells but not flat on it:
    bilinear sampling leaves errors of a few 1e−3 next to sharp error edges, cubic ≈ 1e−5.
    """
    mx, my = Fx.shape
    wx = np.empty(4)
    wy = np.empty(4)
    for a in range(pos.shape[0]):
        si, mi = _lagrange((pos[a, 0] - x0) / dx, mx, wx)
        sj, mj = _lagrange((pos[a, 1] - y0) / dy, my, wy)
        ux = uy = 0.0
        for i in range(mi):
            for j in range(mj):
                w = wx[i] * wy[j]
                ux += w * Fx[si + i, sj + j]
                uy += w * Fy[si + i, sj + j]
        out[a, 0] = ux
        out[a, 1] = uy


def anterpolate_cubic(rho, c, f0x, f0y, out, tmp=None):
    """Spread a cell field onto the nodes of a grid ``c`` times coarser: fine cell (i, j), at
    fractional node index (f0x + i/c, f0y + j/c), gives its value to the 4×4 nearest nodes
    with the weights of 4-point Lagrange (cubic) interpolation; ``out`` (m_x, m_y) is set.

    This is the adjoint of :func:`cubic_sample_cells`: for any cubic f,
    Σ_IJ out_IJ f(node_IJ) = Σ_ij rho_ij f(cell_ij), so the coarse masses have the fine
    field's moments up to order 3 and a smooth kernel convolved with them errs only at 4th
    order in the coarse spacing (a plain block sum keeps only the mass and errs at 1st order
    next to sharp edges of the field). ``tmp``: room for the x pass, (m_x, n_y), kept by a
    caller that updates the spreading later (:func:`anterpolate_tiles`).
    """
    tmp = np.zeros((out.shape[0], rho.shape[1])) if tmp is None else tmp
    every = np.ones((1, 1), dtype=np.bool_)
    anterpolate_tiles(rho, c, f0x, f0y, every, max(rho.shape), tmp, out)


@_PAR
def anterpolate_tiles(rho, c, f0x, f0y, mask, ts, tmp, out):
    """:func:`anterpolate_cubic` where ρ changed: on the fine tiles ``mask`` marks (tiles of
    ``ts`` cells). ``tmp`` (m_x, n_y, the x pass) and ``out`` hold the spreading of the
    previous ρ and are brought up to date with the same operations in the same order as a
    full spreading (so with the same bits); an all-marked mask is the full spreading.

    x pass: tmp[I, j] = Σ_i wx[i, I] ρ[i, j] over the fine rows i whose stencil holds node
    row I, ascending; y pass: out[I, J] = Σ_j wy[j, J] tmp[I, j] likewise, a short dot product
    per node (independent of its neighbours', unlike a scatter's chain through memory). Node
    row I needs recomputing on the fine columns of the marked tiles of the tile rows that feed
    it, and only its own tmp row feeds its out row: in parallel over blocks of node rows.
    """
    nx, ny = rho.shape
    mx, my = out.shape
    ntx, nty = mask.shape
    sx, wx, xlo, xhi = _stencil(nx, mx, f0x, c)
    sy, wy, ylo, yhi = _stencil(ny, my, f0y, c)
    kx, ky = min(4, mx), min(4, my)
    rows = np.zeros((mx, nty), dtype=np.bool_)  # node row × tile column to recompute
    for ti in range(ntx):
        for ci in range(sx[ti * ts], sx[min(nx, (ti + 1) * ts) - 1] + kx):
            for tj in range(nty):
                rows[ci, tj] |= mask[ti, tj]
    runs, nruns = _runs(rows, ts, ny)
    # per node column J: the weights wy[j, J] of its fine columns j = ylo[J] … yhi[J] − 1
    wcol = np.zeros((my, max(1, np.max(yhi - ylo))))
    for j in range(ny):
        for b in range(ky):
            wcol[sy[j] + b, j - ylo[sy[j] + b]] = wy[j, b]
    # x pass in blocks of node rows: each fine row is read once per block and added to the
    # (≤ 4) rows of the block it feeds, in ascending order of fine rows as a gather would
    nblk, bounds = _blocks(mx, 8)
    for blk in nb.prange(nblk):
        c0, c1 = bounds[blk], bounds[blk + 1]
        i0, i1 = nx, 0
        for ci in range(c0, c1):
            for r in range(nruns[ci]):
                for j in range(runs[ci, r, 0], runs[ci, r, 1]):
                    tmp[ci, _U(j)] = 0.0
            if nruns[ci] > 0 and xhi[ci] > xlo[ci]:
                i0, i1 = min(i0, xlo[ci]), max(i1, xhi[ci])
        for i in range(i0, i1):
            for a in range(kx):
                ci = sx[i] + a
                if c0 <= ci < c1:
                    for r in range(nruns[ci]):
                        _axpy(tmp[ci], wx[i, a], rho[i], runs[ci, r, 0], runs[ci, r, 1])
        for ci in range(c0, c1):  # then the y pass on the node columns those runs feed
            row = tmp[ci]
            for r in range(nruns[ci]):
                for cj in range(sy[runs[ci, r, 0]], sy[runs[ci, r, 1] - 1] + ky):
                    out[ci, cj] = _dot(wcol[cj], row, ylo[cj], yhi[cj] - ylo[cj])


@nb.njit(**_JIT)
def _runs(rows, ts, ny):
    """Per node row: its runs of marked tile columns as fine-column ranges [j0, j1)."""
    m, nt = rows.shape
    runs = np.zeros((m, nt // 2 + 1, 2), np.int64)
    nruns = np.zeros(m, np.int64)
    for ci in range(m):
        tj = 0
        while tj < nt:
            start = tj
            while tj < nt and rows[ci, tj]:
                tj += 1
            if tj > start:
                runs[ci, nruns[ci], 0] = start * ts
                runs[ci, nruns[ci], 1] = min(ny, tj * ts)
                nruns[ci] += 1
            tj += 1
    return runs, nruns


@nb.njit(**_JIT)
def _dot(w, x, j0, n):
    """Σ_t w[t]·x[j0 + t], in order (a gather: the columns' sums are independent chains)."""
    v = 0.0
    for t in range(n):
        v += w[_U(t)] * x[_U(j0 + t)]
    return v


@nb.njit(**_JIT)
def _axpy(y, a, x, j0, j1):
    """y[j] += a·x[j] for j in [j0, j1) (unsigned indices: the loop runs in SIMD lanes)."""
    for j in range(j0, j1):
        y[_U(j)] += a * x[_U(j)]


@nb.njit(**_JIT)
def _stencil(n, m, f0, c):
    """Per fine cell (fractional node index f0 + i/c): the first node s of its stencil and the
    weights w (n, 4); per node: the fine cells [lo, hi) whose stencil holds it (contiguous:
    s does not decrease with i)."""
    s = np.empty(n, np.int64)
    w = np.zeros((n, 4))
    buf = np.empty(4)
    k = min(4, m)
    for i in range(n):
        st, _ = _lagrange(f0 + i / c, m, buf)
        s[i] = st
        for a in range(k):
            w[i, a] = buf[a]
    lo = np.full(m, n, np.int64)
    hi = np.zeros(m, np.int64)
    for i in range(n):
        for a in range(k):
            lo[s[i] + a] = min(lo[s[i] + a], i)
            hi[s[i] + a] = max(hi[s[i] + a], i + 1)
    return s, w, lo, hi
