"""The compiled steps of a communication round: the gossip merge and the one-hop delivery.

Tables are (n, n) arrays: ``stamp[r, m]`` the time of the pose receiver r holds for agent m
(−inf: unknown), ``pos[r, m]`` and ``head[r, m]`` that pose (:mod:`dfswarm.sim.communication`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .kernels import _JIT, _PAR, _blocks


@_PAR
def merge_freshest(ptr, senders, stamp, pos, head, t, own_pos, own_head, out_stamp, out_pos,
                   out_head):  # fmt: skip
    """Max-consensus: receiver r takes, for every agent m, the freshest entry among the tables
    of its senders senders[ptr[r] … ptr[r+1]] (rows of ``stamp``/``pos``/``head``; a sender's
    entry for itself is its current pose, stamped ``t``) when it is fresher than its own
    out_stamp[r, m]; of equally fresh entries, the first sender's.

    Two ways to the same result as comparing every (link, entry) pair in order: a receiver
    with few senders (at most n/4) runs over their rows (stamps only, the winners' poses
    copied once at the end); one with many scans, per entry, its senders only
    until one holds the freshest stamp any table holds for m (``best[m]``), which nothing
    beats, and takes a sender's own pose, stamped t, when no table holds anything as fresh.
    Receivers in parallel, in blocks (each receiver's row is its own).
    """
    n = stamp.shape[1]
    best = np.full(n, -np.inf)  # freshest stamp for m over every table but m's own
    for j in range(n):
        for m in range(n):
            if m != j and stamp[j, m] > best[m]:
                best[m] = stamp[j, m]
    nblk, bounds = _blocks(ptr.shape[0] - 1, 64)
    for blk in nb.prange(nblk):
        _merge_block(ptr, senders, stamp, pos, head, t, own_pos, own_head, out_stamp, out_pos,
                     out_head, best, bounds[blk], bounds[blk + 1])  # fmt: skip


@nb.njit(**_JIT)
def _merge_block(ptr, senders, stamp, pos, head, t, own_pos, own_head, out_stamp, out_pos,
                 out_head, best, r0, r1):  # fmt: skip
    """:func:`merge_freshest` for receivers r0 … r1 − 1."""
    n = stamp.shape[1]
    direct = np.full(n, -1, dtype=np.int64)  # receiver r hears m directly (r's mark)
    bs = np.empty(n)  # row path: the freshest stamp so far and whose it is (−1: r's own)
    src = np.empty(n, dtype=np.int64)
    for r in range(r0, r1):
        a, b = ptr[r], ptr[r + 1]
        if a == b:
            continue
        if 4 * (b - a) <= n:  # few senders (a sparse graph: old entries, few early stops)
            for m in range(n):
                bs[m] = out_stamp[r, m]
                src[m] = -1
            for k in range(a, b):
                j = senders[k]
                for m in range(j):
                    v = stamp[j, m]
                    if v > bs[m]:
                        bs[m] = v
                        src[m] = j
                if t > bs[j]:
                    bs[j] = t
                    src[j] = j
                for m in range(j + 1, n):
                    v = stamp[j, m]
                    if v > bs[m]:
                        bs[m] = v
                        src[m] = j
            for m in range(n):
                j = src[m]
                if j < 0:
                    continue
                out_stamp[r, m] = bs[m]
                if j == m:
                    out_pos[r, m, 0], out_pos[r, m, 1] = own_pos[m, 0], own_pos[m, 1]
                    out_head[r, m] = own_head[m]
                else:
                    out_pos[r, m, 0], out_pos[r, m, 1] = pos[j, m, 0], pos[j, m, 1]
                    out_head[r, m] = head[j, m]
            continue
        for k in range(a, b):
            direct[senders[k]] = r
        for m in range(n):
            if direct[m] == r and best[m] < t:  # its own pose, fresher than any table's
                if t > out_stamp[r, m]:
                    out_stamp[r, m] = t
                    out_pos[r, m, 0] = own_pos[m, 0]
                    out_pos[r, m, 1] = own_pos[m, 1]
                    out_head[r, m] = own_head[m]
                continue
            if best[m] <= out_stamp[r, m] and direct[m] != r:
                continue  # nothing any sender holds is fresher
            for k in range(a, b):  # in order, as one comparison per (link, entry)
                j = senders[k]
                if m == j:
                    if t > out_stamp[r, m]:
                        out_stamp[r, m] = t
                        out_pos[r, m, 0] = own_pos[j, 0]
                        out_pos[r, m, 1] = own_pos[j, 1]
                        out_head[r, m] = own_head[j]
                elif stamp[j, m] > out_stamp[r, m]:
                    out_stamp[r, m] = stamp[j, m]
                    out_pos[r, m, 0] = pos[j, m, 0]
                    out_pos[r, m, 1] = pos[j, m, 1]
                    out_head[r, m] = head[j, m]
                    if stamp[j, m] >= best[m] and direct[m] != r:
                        break  # the freshest there is: no later sender beats it


@_PAR
def deliver_own(live, t, own_pos, own_head, stamp, pos, head):
    """New tables (stamp, pos, head): receiver r's entry for m is m's pose now, stamped t,
    where live[r, m] (m's broadcast reached r), else the old one: a copy and a one-hop round
    in one pass."""
    n = stamp.shape[0]
    st = np.empty((n, n))
    ps = np.empty((n, n, 2))
    hd = np.empty((n, n))
    for r in nb.prange(n):
        for m in range(n):
            if live[r, m]:
                st[r, m] = t
                ps[r, m, 0] = own_pos[m, 0]
                ps[r, m, 1] = own_pos[m, 1]
                hd[r, m] = own_head[m]
            else:
                st[r, m] = stamp[r, m]
                ps[r, m, 0] = pos[r, m, 0]
                ps[r, m, 1] = pos[r, m, 1]
                hd[r, m] = head[r, m]
    return st, ps, hd
