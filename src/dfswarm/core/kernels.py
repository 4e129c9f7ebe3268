"""Compiled local kernels (Numba): work only inside each agent's support.

Every kernel takes one footprint (``kind``, flat ``prm``, ``ras`` for rasters) and the agents
that carry it, and loops over the cells of each agent's window: O(N·k²) instead of O(N·G).

Why they are fast (measured, see ``dfswarm bench``):
* each row of an agent's window is cut to the *chord* of the disk that matters (the DF's
  support, or the neighbourhood R of C_i^R): estimated from the circle and settled with the
  very test a cell-by-cell loop would apply, so the cells are exactly the same but the inner
  loops have no branch and touch no cell outside the disk (π/4 of the square window);
* Gaussians are separable (e^(−d²/σ²) = e^(−dx²/σ²)·e^(−dy²/σ²)): splatting a row is one
  multiply-add loop, the local integrals of a row are two dot products; the 1-D factors
  come from two exponentials per axis and a running product (:func:`_gauss_1d`);
* inner loops index with unsigned integers and sums are compiled with reassociation allowed
  (``_SUM``) so that LLVM vectorises them; this changes results only by rounding
  (≈1e−15 relative);
* agents are visited in spatial order (:func:`_order`), so consecutive windows overlap and
  come from cache (1.6× on a 1024² grid with 10,000 agents).

Results match the dense reference (:mod:`dfswarm.engine` ``backend="reference"``; the tests
compare the two).

The potential-field kernels (Eq. 15 summed directly, its near part, the far field's
interpolation and spreading) are in :mod:`dfswarm.core.pf_kernels`.

Parameter vectors (see ``Footprint.params``), by the footprint's kernel code ``kind``
(:data:`dfswarm.core.footprints.GAUSSIAN`, ``DISK``, ``RASTER``; a footprint with another code
never reaches these kernels, see :func:`dfswarm.core.footprints.kernel_code`):
  gaussian ``[a, σ, R, support]``; disk ``[a, r, edge, support]``;
  raster ``[m, n, cell, support, oriented]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .footprints import DISK, GAUSSIAN, RASTER
from .jit import nb, njit_dual

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
# Parallel kernels: prange over blocks of agents (or bands of grid rows), compiled serially
# and in parallel (see :func:`.jit.njit_dual`).
_PAR = njit_dual(**_JIT)
# Only for loops that add up terms: reassociation (SIMD) and fused multiply-adds, nothing
# that changes a comparison or a NaN.
_SUM: dict[str, Any] = {**_JIT, "fastmath": {"reassoc", "nsz", "contract"}}
# Inner loops index with unsigned integers: a signed index makes Numba emit the negative-index
# wrap-around, which keeps LLVM from vectorising the loop (≈3–5× slower). Indices are ≥ 0 here.
_U = nb.uint64


@nb.njit(**_JIT)
def _span(c, r, o, h, n):
    """Index range [i0, i1) of cell centres o + i·h within [c − r, c + r]."""
    i0 = max(0, int(math.ceil((c - r - o) / h)))
    i1 = min(n, int(math.floor((c + r - o) / h)) + 1)
    return i0, max(i0, i1)


@nb.njit(inline="always", **_JIT)
def _inside(ox2, oy2, lim, strict):
    d2 = ox2 + oy2
    return d2 < lim if strict else d2 <= lim


@nb.njit(inline="always", **_JIT)
def _chord(ox2, oy2, lim, strict, c, inv_h):
    """The cells [ja, jb) of one window row with ox² + oy²[j] < lim (or ≤ lim, not ``strict``).

    The passing cells form one run (oy grows with j, so d² falls then rises). Its ends are
    estimated from the circle, |oy| < √(lim − ox²) around the centre ``c`` (window index
    units, ``inv_h`` = 1/cell), then settled by the exact test, so the run is exactly what a
    cell-by-cell test gives. Rows do not depend on each other and the settling loops nearly
    never iterate, so this costs a square root and four tests per row.
    """
    rem = lim - ox2
    return _chord_w(ox2, oy2, lim, strict, c, math.sqrt(rem) * inv_h if rem >= 0.0 else -1.0)


@nb.njit(inline="always", **_JIT)
def _chord_w(ox2, oy2, lim, strict, c, w):
    """:func:`_chord` from its estimated half-width ``w`` (window index units; < 0: no cell),
    for kernels that compute the square roots of all their rows at once (in SIMD lanes)."""
    n = oy2.shape[0]
    if w < 0.0 or n == 0:  # then ox² > lim: no cell of the row passes
        return 0, 0
    ja = min(max(int(math.ceil(c - w)), 0), n)
    jb = min(max(int(math.floor(c + w)) + 1, ja), n)
    while ja > 0 and _inside(ox2, oy2[ja - 1], lim, strict):
        ja -= 1
    while ja < jb and not _inside(ox2, oy2[ja], lim, strict):
        ja += 1
    jb = max(jb, ja)
    while jb < n and _inside(ox2, oy2[jb], lim, strict):
        jb += 1
    while jb > ja and not _inside(ox2, oy2[jb - 1], lim, strict):
        jb -= 1
    return ja, jb


@nb.njit(**_JIT)
def _offsets(p, o, h, j0, j1, off, sq):
    """Fill off[j − j0] = o + j·h − p and sq = off² for the window's cells j0 … j1−1; return
    the position of p in window index units."""
    for j in range(j0, j1):
        v = o + j * h - p
        off[j - j0] = v
        sq[j - j0] = v * v
    return (p - o) / h - j0


def _order(pos, x0, y0, dx, dy, tile):
    """Agents in strips of ``tile`` cells along x, by y within a strip: neighbours in this
    order share most of their windows, which then come from cache (1.6× on a 1024² grid).
    Only the summation order of overlapping DFs changes (rounding). A stable sort, in NumPy
    (compiling one costs seconds on the first run; the order is the same)."""
    if len(pos) <= 1:  # nothing to order (one agent's group: an aerial mission binds those)
        return np.zeros(len(pos), dtype=np.int64)
    if len(pos) <= _FEW:
        try:
            return _order_few(pos, x0, y0, dx, dy, tile)
        except ValueError:  # a NaN coordinate: NumPy's path orders it as it always has
            pass
    fx = (pos[:, 0] - x0) / dx
    fy = (pos[:, 1] - y0) / dy
    for f in (fx, fy):
        np.maximum(f, -1.0, out=f)
        np.minimum(f, 1e9, out=f)
    key = fx.astype(np.int64) // tile * 2_000_000_001 + fy.astype(np.int64)
    return np.argsort(key, kind="stable")


_FEW = 16  # below this many agents, NumPy's calls cost more than the sort (16 µs for 5 agents)


def _order_few(pos, x0, y0, dx, dy, tile):
    """:func:`_order` in plain Python, the same order: the same float arithmetic, truncation
    (``int``) and floor division, and a stable sort of the same keys as (strip, row) pairs."""
    keys = []
    for px, py in pos.tolist():
        fx = min(max((px - x0) / dx, -1.0), 1e9)
        fy = min(max((py - y0) / dy, -1.0), 1e9)
        keys.append((int(fx) // tile, int(fy)))
    return np.array(sorted(range(len(keys)), key=keys.__getitem__), dtype=np.int64)


def _width_py(r, h):
    """An upper bound on the number of cells of one window row (see :func:`_span`)."""
    return int(2.0 * r / h) + 3


_width = nb.njit(**_JIT)(_width_py)


@nb.njit(**_JIT)
def _raster_at(ras, cell, lu, lv):
    """Bilinear value of a raster (agent at its centre, zero outside) and its gradient."""
    m, n = ras.shape
    a = lu / cell + 0.5 * (m - 1)
    b = lv / cell + 0.5 * (n - 1)
    a0 = int(math.floor(a))
    b0 = int(math.floor(b))
    ta = a - a0
    tb = b - b0
    v00 = ras[a0, b0] if (0 <= a0 < m and 0 <= b0 < n) else 0.0
    v10 = ras[a0 + 1, b0] if (0 <= a0 + 1 < m and 0 <= b0 < n) else 0.0
    v01 = ras[a0, b0 + 1] if (0 <= a0 < m and 0 <= b0 + 1 < n) else 0.0
    v11 = ras[a0 + 1, b0 + 1] if (0 <= a0 + 1 < m and 0 <= b0 + 1 < n) else 0.0
    v = (1 - ta) * (1 - tb) * v00 + ta * (1 - tb) * v10 + (1 - ta) * tb * v01 + ta * tb * v11
    du = ((1 - tb) * (v10 - v00) + tb * (v11 - v01)) / cell
    dv = ((1 - ta) * (v01 - v00) + ta * (v11 - v10)) / cell
    return v, du, dv


@nb.njit(**_JIT)
def _turn(kind, prm, heading):
    """(cos θ, sin θ) for an oriented raster; a DF that does not turn ignores the heading."""
    if kind == RASTER and prm[4] != 0.0:
        return math.cos(heading), math.sin(heading)
    return 1.0, 0.0


@nb.njit(**_JIT)
def _cell(kind, prm, ras, ox, oy, c, s):
    """Value and pose derivatives (∂/∂px, ∂/∂py, ∂/∂θ) of a disk (``kind`` DISK) or raster
    (RASTER) DF at offset o: the compiled copies of ``DiskFootprint.evaluate`` and
    ``RasterFootprint.evaluate`` (tests/test_contracts.py compares them)."""
    if kind == DISK:  # disk with an edge ramp
        a, r, w = prm[0], prm[1], prm[2]
        d = math.sqrt(ox * ox + oy * oy)
        v = a * min(1.0, max(0.0, (r - d) / w + 0.5))
        if abs(d - r) < 0.5 * w and d > 0.0:
            k = a / (w * d)
            return v, k * ox, k * oy, 0.0
        return v, 0.0, 0.0, 0.0
    # raster
    lu = c * ox + s * oy
    lv = -s * ox + c * oy
    v, vu, vv = _raster_at(ras, prm[2], lu, lv)
    dth = (vu * lv - vv * lu) if prm[4] != 0.0 else 0.0
    return v, -(c * vu - s * vv), -(s * vu + c * vv), dth


@nb.njit(**_JIT)
def _value(kind, prm, ras, ox, oy, c, s):
    """The value alone of any compiled DF at offset o (the one per-cell definition the
    splat-by-splat kernels of :mod:`dfswarm.core.estimate` use): a Gaussian's
    a·e^(−d²/σ²) inside its cut, else :func:`_cell`'s."""
    if kind == GAUSSIAN:
        lim, inv = _gauss_lim(prm)
        d2 = ox * ox + oy * oy
        return prm[0] * math.exp(-d2 * inv) if d2 < lim else 0.0
    v, _, _, _ = _cell(kind, prm, ras, ox, oy, c, s)
    return v


@nb.njit(**_JIT)
def _gauss_lim(prm):
    """Squared radius of a Gaussian's cut (strict test d² < lim) and 1/σ²."""
    supp = prm[3]
    return (prm[2] * prm[2] if prm[2] < supp else supp * supp), 1.0 / (prm[1] * prm[1])


@nb.njit(**_JIT)
def _gauss_table(h, inv, m):
    """Q[k] = e^(−(k·h)²/σ²), k = 0 … m−1 (shared by every agent of a call)."""
    Q = np.empty(m)
    for k in range(m):
        Q[k] = math.exp(-(k * h) * (k * h) * inv)
    return Q


@nb.njit(**_JIT)
def _gauss_1d(off, n, h, inv, Q, out, csum):
    """out[j] = e^(−off[j]²/σ²) for the n offsets off[j] = o_c + (j − c)·h of a window axis,
    and running sums csum[j] = Σ_{l<j} out[l].

    With o_c the offset nearest 0: (o_c + k h)² = o_c² + 2 o_c k h + k² h², so
    out[c + k] = e^(−o_c²/σ²) · g^k · Q[|k|], g = e^(−2 o_c h/σ²): two exponentials per axis
    instead of n (the products drift by ≈ k ulp, ~1e−14).
    """
    if n == 0:
        csum[0] = 0.0
        return
    c = 0
    for j in range(1, n):
        if abs(off[j]) < abs(off[c]):
            c = j
    oc = off[c]
    e0 = math.exp(-oc * oc * inv)
    if abs(oc) <= h and e0 > 0.0 and n <= Q.shape[0]:
        out[c] = e0
        g = math.exp(-2.0 * oc * h * inv)
        p = e0
        for k in range(1, n - c):
            p *= g
            out[c + k] = p * Q[k]
        g = math.exp(2.0 * oc * h * inv)
        p = e0
        for k in range(1, c + 1):
            p *= g
            out[c - k] = p * Q[k]
    else:  # the point is far outside the window: plain exponentials
        for j in range(n):
            out[j] = math.exp(-off[j] * off[j] * inv)
    csum[0] = 0.0
    for j in range(n):
        csum[j + 1] = csum[j] + out[j]


@nb.njit(**_JIT)
def _widen(ox2, oy2, lim, ja, jb):
    """Extend the run [ja, jb) (cells with d² < lim) to the cells with d² ≤ lim."""
    n = oy2.shape[0]
    while ja > 0 and _inside(ox2, oy2[ja - 1], lim, False):
        ja -= 1
    while jb < n and _inside(ox2, oy2[jb], lim, False):
        jb += 1
    return ja, jb


@nb.njit(**_SUM)
def _add_row(out, i, j0, ja, jb, a, ey):
    for j in range(ja, jb):
        out[i, _U(j0 + j)] += a * ey[_U(j)]


@nb.njit(**_SUM)
def _wdot2(W, i, j0, ja, jb, x, y):
    """(Σ W[i, j0 + j]·x[j], Σ W[i, j0 + j]·y[j]) over [ja, jb)."""
    s0 = s1 = 0.0
    for j in range(ja, jb):
        w = W[i, _U(j0 + j)]
        s0 += w * x[_U(j)]
        s1 += w * y[_U(j)]
    return s0, s1


@nb.njit(**_SUM)
def _rsum(F, i, j0, ja, jb):
    s = 0.0
    for j in range(ja, jb):
        s += F[i, _U(j0 + j)]
    return s


@nb.njit(**_JIT)
def _flat_raster(kind, prm):
    """An unoriented raster: its values along a window row come from one interpolated
    raster row (:func:`_raster_row`), without the per-cell bilinear set-up."""
    return kind == RASTER and prm[4] == 0.0


@nb.njit(**_JIT)
def _raster_cols(prm, oy, n, colb, colt):
    """For the window's columns j: index k of the pixel below (into a raster row padded with
    one zero in front and two behind, so a column beyond the raster reads zeros) and the
    bilinear weight tb of the pixel after it. Returns the columns [lo, hi) that can be
    non-zero (the others are not visited: they would add exactly 0)."""
    nn = int(prm[1])
    cell = prm[2]
    lo, hi = n, 0
    for j in range(n):
        b = oy[j] / cell + 0.5 * (nn - 1)
        b0 = math.floor(b)
        colt[j] = b - b0
        k = int(b0) + 1
        if 0 <= k <= nn:
            colb[j] = k
            lo = min(lo, j)
            hi = j + 1
        else:
            colb[j] = nn + 1
    return lo, max(lo, hi)


@nb.njit(**_JIT)
def _raster_row(ras, prm, ox, rv, rdu):
    """The raster interpolated at the window row's offset ``ox`` (rv, padded like
    :func:`_raster_cols`) and its ∂/∂u (rdu); False when the row misses the raster."""
    m, nn = ras.shape
    cell = prm[2]
    a = ox / cell + 0.5 * (m - 1)
    a0 = int(math.floor(a))
    if a0 < -1 or a0 >= m:
        return False
    ta = a - a0
    rv[0] = rdu[0] = 0.0
    rv[nn + 1] = rdu[nn + 1] = rv[nn + 2] = rdu[nn + 2] = 0.0
    for k in range(nn):
        v0 = ras[a0, k] if a0 >= 0 else 0.0
        v1 = ras[a0 + 1, k] if a0 + 1 < m else 0.0
        rv[k + 1] = (1 - ta) * v0 + ta * v1
        rdu[k + 1] = (v1 - v0) / cell
    return True


@nb.njit(**_JIT)
def _blocks(n, per):
    """Split n items into ≥ 1 contiguous blocks of about ``per`` items: (count, bounds)."""
    nblk = max(1, min(n, (n + per - 1) // per))
    return nblk, np.array([(b * n) // nblk for b in range(nblk + 1)], dtype=np.int64)


@nb.njit(**_JIT)
def _disk_local(prm, W, E, i0, i1, x0, dx, px, j0, jc, oy, sq, ivy, R2):
    """(Σ ∂D/∂p·W, Σ D, C^R) of a disk DF over its window: the flat inside (value a, no
    gradient) is counted, not visited; only the ramp's cells are evaluated."""
    a, r, w = prm[0], prm[1], prm[2]
    supp = prm[3]
    inner = (r - 0.5 * w) * (1.0 - 1e-9)
    lim_in = inner * inner if inner > 0.0 else -1.0
    gx = gy = cap = con = 0.0
    for i in range(i0, i1):
        ox = x0 + i * dx - px
        ox2 = ox * ox
        ja, jb = _chord(ox2, sq, supp * supp, False, jc, ivy)
        ka, kb = _chord(ox2, sq, R2, False, jc, ivy)
        if jb > ja:
            fa, fb = _chord(ox2, sq, lim_in, True, jc, ivy) if lim_in > 0.0 else (ja, ja)
            fa, fb = max(fa, ja), min(fb, jb)
            if fb <= fa:
                fa = fb = ja
            cap += a * (fb - fa)
            con += a * max(0, min(fb, kb) - max(fa, ka))
            for lo, hi in ((ja, fa), (fb, jb)):  # the two stretches of the ramp
                for j in range(lo, hi):
                    v, vx, vy, _ = _cell(DISK, prm, W, ox, oy[j], 1.0, 0.0)
                    wt = W[i, j0 + j]
                    gx += vx * wt
                    gy += vy * wt
                    cap += v
                    if ka <= j < kb:
                        con += v
        if kb > ka:
            con += _rsum(E, i, j0, ka, kb)
    return gx, gy, cap, con


def local(kind, prm, ras, pos, th, x0, y0, dx, dy, W, E, R, out):
    """Per-agent integrals over its own window, in one pass (area factors applied by caller).

    out[:, 0:2] = Σ ∂D_i/∂p · W      (−∂J/∂p_i when W = f′(E)·σ·ΔA, Eq. 8)
    out[:, 2]   = Σ ∂D_i/∂θ · W
    out[:, 3]   = Σ D_i              (∫_Q D_i / ΔA, the agent's capacity)
    out[:, 4]   = Σ_{|q−p|≤R} (E + D_i)   (C_i^R / ΔA, Eq. 16; only when R > 0)

    For Gaussians an empty ``W`` (shape (0, 0)) skips the first two (the switching law needs
    them only for the agents its rule sends to the gradient law).

    A Gaussian's value is e_i·e_j on the window (e_i = a·e^(−o_i²/σ²), e_j = e^(−o_j²/σ²)), so
    each row needs only Σ_j W_ij e_j and Σ_j W_ij e_j o_j over its chord (two SIMD dot
    products), Σ_j E_ij over the neighbourhood's chord and, from running sums of e_j, Σ_j e_j.

    In parallel over blocks of agents (each agent's sums are its own: results do not depend
    on the number of threads); Gaussians and the other shapes are separate kernels.
    """
    fn = _local_gauss if kind == GAUSSIAN else _local_shape
    order = _order(pos, x0, y0, dx, dy, max(_width_py(max(prm[3], R), dx), 16))
    fn(kind, prm, ras, pos, th, x0, y0, dx, dy, W, E, R, out, order)


@_PAR
def _local_gauss(kind, prm, ras, pos, th, x0, y0, dx, dy, W, E, R, out, order):
    reach = max(prm[3], R)
    m = _width(reach, dy)
    mx = _width(reach, dx)
    lim, inv = _gauss_lim(prm)
    Qx, Qy = _gauss_table(dx, inv, mx), _gauss_table(dy, inv, m)
    same = R * R == lim  # the neighbourhood is the DF's disk (≤ instead of <)
    nblk, bounds = _blocks(order.shape[0], 64)
    for blk in nb.prange(nblk):
        oy, oy2, ey, csum = np.empty(m), np.empty(m), np.empty(m), np.empty(m + 1)
        ox_, ex, xsum = np.empty(mx), np.empty(mx), np.empty(mx + 1)
        eyo = np.empty(m)
        for t in range(bounds[blk], bounds[blk + 1]):
            a = order[t]
            _local_gauss_agent(
                kind, prm, ras, pos[a, 0], pos[a, 1], th[a], x0, y0, dx, dy, W, E, R,
                lim, inv, Qx, Qy, same, oy, oy2, ey, csum, ox_, ex, xsum, eyo, out[a],
            )  # fmt: skip


@_PAR
def _local_shape(kind, prm, ras, pos, th, x0, y0, dx, dy, W, E, R, out, order):
    reach = max(prm[3], R)
    m = _width(reach, dy)
    nblk, bounds = _blocks(order.shape[0], 64)
    for blk in nb.prange(nblk):
        oy, oy2 = np.empty(m), np.empty(m)
        colb, colt = np.empty(m, np.int64), np.empty(m)
        rv, rdu = np.empty(ras.shape[1] + 3), np.empty(ras.shape[1] + 3)
        for t in range(bounds[blk], bounds[blk + 1]):
            a = order[t]
            _local_shape_agent(
                kind, prm, ras, pos[a, 0], pos[a, 1], th[a], x0, y0, dx, dy, W, E, R,
                oy, oy2, out[a], colb, colt, rv, rdu,
            )  # fmt: skip


@nb.njit(**_JIT)
def _local_gauss_agent(
    kind, prm, ras, px, py, tha, x0, y0, dx, dy, W, E, R,
    lim, inv, Qx, Qy, same, oy, oy2, ey, csum, ox_, ex, xsum, eyo, res,
):  # fmt: skip
    """The integrals of :func:`local` for one agent with a Gaussian DF, into ``res`` (5,); an
    empty ``W`` (shape (0, 0)) skips −∂J/∂p (res[0:2] = 0)."""
    nx, ny = E.shape
    descent = W.shape[0] > 0
    supp = prm[3]
    reach = max(supp, R)
    R2 = R * R
    ivy = 1.0 / dy
    i0, i1 = _span(px, reach, x0, dx, nx)
    j0, j1 = _span(py, reach, y0, dy, ny)
    n = j1 - j0
    jc = _offsets(py, y0, dy, j0, j1, oy, oy2)
    sq = oy2[:n]
    gx = gy = gt = cap = con = 0.0
    _gauss_1d(oy, n, dy, inv, Qy, ey, csum)
    for i in range(i0, i1):
        ox_[i - i0] = x0 + i * dx - px
    _gauss_1d(ox_, i1 - i0, dx, inv, Qx, ex, xsum)
    for j in range(n):
        eyo[j] = ey[j] * oy[j]
    for i in range(i0, i1):
        ox = x0 + i * dx - px
        ox2 = ox * ox
        ja, jb = _chord(ox2, sq, lim, True, jc, ivy)
        if same and jb > ja:
            ka, kb = _widen(ox2, sq, R2, ja, jb)
        else:
            ka, kb = _chord(ox2, sq, R2, False, jc, ivy)
        if jb > ja:
            e = prm[0] * ex[i - i0]
            if descent:
                s0, s1 = _wdot2(W, i, j0, ja, jb, ey, eyo)
                gx += e * ox * s0
                gy += e * s1
            cap += e * (csum[jb] - csum[ja])
            la, lb = max(ja, ka), min(jb, kb)
            if lb > la:
                con += e * (csum[lb] - csum[la])
        if kb > ka:
            con += _rsum(E, i, j0, ka, kb)
    k = 2.0 * inv
    gx *= k
    gy *= k
    res[0] = gx
    res[1] = gy
    res[2] = gt
    res[3] = cap
    res[4] = con


@nb.njit(**_JIT)
def _local_shape_agent(
    kind, prm, ras, px, py, tha, x0, y0, dx, dy, W, E, R,
    oy, oy2, res, colb, colt, rv, rdu,
):  # fmt: skip
    """The integrals of :func:`local` for one agent with a disk or raster DF, into ``res``."""
    nx, ny = W.shape
    supp = prm[3]
    reach = max(supp, R)
    R2 = R * R
    s2 = supp * supp
    ivy = 1.0 / dy
    i0, i1 = _span(px, reach, x0, dx, nx)
    j0, j1 = _span(py, reach, y0, dy, ny)
    n = j1 - j0
    jc = _offsets(py, y0, dy, j0, j1, oy, oy2)
    sq = oy2[:n]
    gx = gy = gt = cap = con = 0.0
    if kind == DISK:
        gx, gy, cap, con = _disk_local(prm, W, E, i0, i1, x0, dx, px, j0, jc, oy, sq, ivy, R2)
    elif _flat_raster(kind, prm):
        lo, hi = _raster_cols(prm, oy, n, colb, colt)
        cell = prm[2]
        for i in range(i0, i1):
            ox = x0 + i * dx - px
            ox2 = ox * ox
            ja, jb = _chord(ox2, sq, s2, False, jc, ivy)
            ja, jb = max(ja, lo), min(jb, hi)
            ka, kb = _chord(ox2, sq, R2, False, jc, ivy)
            if jb > ja and _raster_row(ras, prm, ox, rv, rdu):
                for j in range(ja, jb):
                    k, tb = colb[j], colt[j]
                    v = (1 - tb) * rv[k] + tb * rv[k + 1]
                    w = W[i, _U(j0 + j)]
                    gx -= ((1 - tb) * rdu[k] + tb * rdu[k + 1]) * w
                    gy -= (rv[k + 1] - rv[k]) / cell * w
                    cap += v
                    if ka <= j < kb:
                        con += v
            if kb > ka:
                con += _rsum(E, i, j0, ka, kb)
    else:
        c, s = _turn(kind, prm, tha)
        for i in range(i0, i1):
            ox = x0 + i * dx - px
            ox2 = ox * ox
            ja, jb = _chord(ox2, sq, s2, False, jc, ivy)
            ka, kb = _chord(ox2, sq, R2, False, jc, ivy)
            for j in range(ja, jb):
                v, vx, vy, vt = _cell(kind, prm, ras, ox, oy[j], c, s)
                w = W[i, j0 + j]
                gx += vx * w
                gy += vy * w
                gt += vt * w
                cap += v
                if ka <= j < kb:
                    con += v
            if kb > ka:
                con += _rsum(E, i, j0, ka, kb)
    res[0] = gx
    res[1] = gy
    res[2] = gt
    res[3] = cap
    res[4] = con
