"""Disks with one parameter row per agent: the members of altitude-dependent DFs.

Once agents choose their altitude, every agent's DF is a disk of its own radius and amplitude
(a round camera's member at its height). Bound as one engine group per agent, a step paid one
Python call per agent and kernel; bound as one *row group* (:meth:`Engine.bind` with
``per_agent=True``) it pays one call for the whole swarm. The kernels below run, for each
agent, exactly the per-agent code of :func:`dfswarm.core.splat.splat` and
:func:`dfswarm.core.kernels.local` for a disk (``_disk_rows``, ``_local_shape_agent``) with that
agent's row, and the splat adds the agents in their order, as one call per agent in that order
would: the same operations on every cell.
"""

from __future__ import annotations

import numpy as np

from .footprints import DISK
from .jit import nb
from .kernels import _JIT, _PAR, _blocks, _local_shape_agent, _width
from .splat import _band_rows, _disk_rows, band_window

# a disk's rows: amplitude, radius, ramp width, support (DiskFootprint.params)
ROW = 4


def splat_disks(rows, pos, x0, y0, dx, dy, out):
    """out += Σ_a D_a, agent a a disk with parameters ``rows[a]`` at ``pos[a]``, in index
    order (in parallel over bands of grid rows, as :func:`dfswarm.core.splat.splat`)."""
    bands = _band_rows(pos, float(rows[:, 3].max()), x0, dx, out.shape[0])
    _splat_disks(rows, pos, x0, y0, dx, dy, out, bands)


@_PAR
def _splat_disks(rows, pos, x0, y0, dx, dy, out, bands):
    nx, ny = out.shape
    m = _width(_largest(rows), dy)
    ivy = 1.0 / dy
    for band in nb.prange(bands.shape[0] - 1):
        r0, r1 = bands[band], bands[band + 1]
        oy, oy2 = np.empty(m), np.empty(m)
        for a in range(pos.shape[0]):
            prm = rows[a]
            supp = prm[3]
            px, py = pos[a, 0], pos[a, 1]
            b0, b1, j0, j1, jc = band_window(px, py, supp, x0, y0, dx, dy, nx, ny, r0, r1, oy,
                                             oy2)  # fmt: skip
            if b1 <= b0:
                continue
            _disk_rows(prm, out, b0, b1, x0, dx, px, j0, jc, oy, oy2[: j1 - j0], ivy)


@_PAR
def local_disks(rows, pos, x0, y0, dx, dy, W, E, R, out):
    """The integrals of :func:`dfswarm.core.kernels.local` (out (n, 5)) for disks with one
    parameter row per agent (in parallel over blocks of agents: each agent's sums are its
    own)."""
    m = _width(max(_largest(rows), R), dy)
    nblk, bounds = _blocks(pos.shape[0], 64)
    ras = np.zeros((1, 1))
    for blk in nb.prange(nblk):
        oy, oy2 = np.empty(m), np.empty(m)
        colb, colt = np.empty(m, np.int64), np.empty(m)
        rv, rdu = np.empty(4), np.empty(4)
        for a in range(bounds[blk], bounds[blk + 1]):
            _local_shape_agent(
                DISK, rows[a], ras, pos[a, 0], pos[a, 1], 0.0, x0, y0, dx, dy, W, E, R,
                oy, oy2, out[a], colb, colt, rv, rdu,
            )  # fmt: skip


@nb.njit(**_JIT)
def _largest(rows):
    s = 0.0
    for a in range(rows.shape[0]):
        s = max(s, rows[a, 3])
    return s
