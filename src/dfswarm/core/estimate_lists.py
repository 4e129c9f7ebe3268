"""Which DFs each agent's estimate needs: the splat lists of :mod:`dfswarm.core.estimate` (Numba).

For agent a and each bound DF (slot) c of a task, owned by agent j: a knows j exactly (its table
holds j's current pose), wrongly (a stale pose), or not at all. Ê_a is then

* base E: + D_c(p_j) for every slot a does not know exactly, − D_c(p̂_j) for every stale one;
* base D*: − D_c(p_a) for its own slots, − D_c(p̂_j) for every slot it knows;

and only the splats that *matter* are kept: within ``reach`` (+ the DF's support) of p_a, or,
without a reach, those whose square (half side = support) holds a cell where D* > 0 (a summed
area table). Per agent the base with fewer splats is taken; an agent that knows every other
slot exactly needs none (base E). One pass counts, a second fills; the rows come in the order
(+ true, − stale) or (− own, − known), each in slot order.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kernels import _JIT, _PAR


@nb.njit(**_JIT)
def _touches(sat, x, y, s, x0, y0, dx, dy):
    """Whether the square of half side s around (x, y) holds a cell where D* > 0."""
    nx, ny = sat.shape[0] - 1, sat.shape[1] - 1
    i0 = int(min(max(math.ceil((x - s - x0) / dx), 0.0), nx))
    i1 = int(min(max(math.floor((x + s - x0) / dx) + 1.0, 0.0), nx))
    j0 = int(min(max(math.ceil((y - s - y0) / dy), 0.0), ny))
    j1 = int(min(max(math.floor((y + s - y0) / dy) + 1.0, 0.0), ny))
    i1, j1 = max(i1, i0), max(j1, j0)
    return (sat[i1, j1] - sat[i0, j1] - sat[i1, j0] + sat[i0, j0]) > 0


@nb.njit(**_JIT)
def _matters(a, x, y, s, reach, sat, x0, y0, dx, dy, pos):
    if reach.size > 0:  # within reach of the agent (+ the DF's support)
        lim = (reach[a] + s) * (reach[a] + s)
        ox, oy = x - pos[0], y - pos[1]
        return ox * ox + oy * oy <= lim
    return _touches(sat, x, y, s, x0, y0, dx, dy)


@nb.njit(**_JIT)
def _matters_true(r, c, x, y, s, reach, true_need, pos):
    """As :func:`_matters` at slot c's true pose (its D* test done once per slot)."""
    if reach.size > 0:
        lim = (reach[r] + s) * (reach[r] + s)
        ox, oy = x - pos[0], y - pos[1]
        return ox * ox + oy * oy <= lim
    return true_need[c]


@nb.njit(**_JIT)
def _put(rows, at, f, x, y, th, sign):
    rows[at, 0], rows[at, 1], rows[at, 2], rows[at, 3], rows[at, 4] = f, x, y, th, sign


@nb.njit(**_JIT)
def _on_e(r, a, fill, rows, at, sa, sf, ss, known, exact, tpos, thead, positions, headings,
          reach, true_need, sat, x0, y0, dx, dy):  # fmt: skip
    """Base E: + the true DF of every slot a does not know exactly, then − the believed DF of
    every stale one. Returns (count, whether any slot is known wrongly or not at all)."""
    pa = positions[a]
    n = 0
    wrong = False
    for c in range(sa.size):
        j = sa[c]
        if j == a or exact[a, j]:
            continue
        wrong = True
        if _matters_true(r, c, positions[j, 0], positions[j, 1], ss[c], reach, true_need, pa):
            if fill:
                _put(rows, at + n, sf[c], positions[j, 0], positions[j, 1], headings[j], 1.0)
            n += 1
    for c in range(sa.size):
        j = sa[c]
        if j == a or exact[a, j] or not known[a, j]:
            continue
        if _matters(r, tpos[a, j, 0], tpos[a, j, 1], ss[c], reach, sat, x0, y0, dx, dy, pa):
            if fill:
                _put(rows, at + n, sf[c], tpos[a, j, 0], tpos[a, j, 1], thead[a, j], -1.0)
            n += 1
    return n, wrong


@nb.njit(**_JIT)
def _on_d(r, a, fill, rows, at, sa, sf, ss, known, tpos, thead, positions, headings, reach,
          true_need, sat, x0, y0, dx, dy):  # fmt: skip
    """Base D*: − a's own DFs (true pose), then − the believed DF of every slot it knows."""
    pa = positions[a]
    n = 0
    for c in range(sa.size):
        j = sa[c]
        if j == a and _matters_true(r, c, pa[0], pa[1], ss[c], reach, true_need, pa):
            if fill:
                _put(rows, at + n, sf[c], pa[0], pa[1], headings[a], -1.0)
            n += 1
    for c in range(sa.size):
        j = sa[c]
        if j == a or not known[a, j]:
            continue
        if _matters(r, tpos[a, j, 0], tpos[a, j, 1], ss[c], reach, sat, x0, y0, dx, dy, pa):
            if fill:
                _put(rows, at + n, sf[c], tpos[a, j, 0], tpos[a, j, 1], thead[a, j], -1.0)
            n += 1
    return n


@_PAR
def splat_lists(agents, sa, sf, ss, known, exact, tpos, thead, positions, headings, reach,
                true_need, sat, x0, y0, dx, dy):  # fmt: skip
    """(base, ptr, rows): per agent of ``agents`` its base (0: E, 1: D*) and its splats as a
    CSR list of rows (footprint, x, y, θ, sign). ``reach`` of size 0: keep the splats that
    touch D* > 0 (``sat``: its summed-area table, (nx + 1, ny + 1); ``true_need``: that test
    at each slot's true pose). Agents in parallel: each counts, then fills its own rows."""
    na = agents.size
    base = np.zeros(na, dtype=np.int8)
    count = np.zeros(na, dtype=np.int64)
    rows = np.zeros((0, 5))
    for r in nb.prange(na):  # count
        a = agents[r]
        ne, wrong = _on_e(r, a, False, rows, 0, sa, sf, ss, known, exact, tpos, thead,
                          positions, headings, reach, true_need, sat, x0, y0, dx, dy)  # fmt: skip
        if wrong:  # else a knows every other slot exactly: no splat at all
            nd = _on_d(r, a, False, rows, 0, sa, sf, ss, known, tpos, thead, positions,
                       headings, reach, true_need, sat, x0, y0, dx, dy)  # fmt: skip
            base[r] = 1 if nd < ne else 0
            count[r] = min(nd, ne)
    ptr = np.zeros(na + 1, dtype=np.int64)
    for r in range(na):
        ptr[r + 1] = ptr[r] + count[r]
    rows = np.zeros((ptr[na], 5))
    for r in nb.prange(na):  # fill
        if ptr[r + 1] == ptr[r]:
            continue
        if base[r] == 0:
            _on_e(r, agents[r], True, rows, ptr[r], sa, sf, ss, known, exact, tpos, thead,
                  positions, headings, reach, true_need, sat, x0, y0, dx, dy)  # fmt: skip
        else:
            _on_d(r, agents[r], True, rows, ptr[r], sa, sf, ss, known, tpos, thead, positions,
                  headings, reach, true_need, sat, x0, y0, dx, dy)  # fmt: skip
    return base, ptr, rows


@_PAR
def known_exact(stamp, tpos, thead, positions, headings):
    """(known, exact), (n, n): agent a holds an entry for j ≠ a, and that entry is j's pose
    now (the same position and heading, to the bit)."""
    n = stamp.shape[0]
    known = np.zeros((n, n), dtype=np.bool_)
    exact = np.zeros((n, n), dtype=np.bool_)
    for a in nb.prange(n):
        for j in range(n):
            if j != a and stamp[a, j] > -np.inf and stamp[a, j] < np.inf:
                known[a, j] = True
                exact[a, j] = (tpos[a, j, 0] == positions[j, 0]
                               and tpos[a, j, 1] == positions[j, 1]
                               and thead[a, j] == headings[j])  # fmt: skip
    return known, exact
