"""Incremental evaluation: from one instant to the next, recompute only where D can change.

Between two evaluations with the same agents, tasks and static D*, D changes only inside the
windows of the agents that moved (old and new), so only the grid's tiles that those windows
reach (:mod:`.fieldpass`) are recomputed: zeroed, every agent reaching them splatted again
(:func:`dfswarm.core.splat.splat_tiles`, same order and operations as a full splat), then
E, W, ρ and the tiles' shares of J. A cell's value is a fixed sum in a fixed order, so the
result is bit-identical to a full evaluation (a test checks it on random moves). Few agents on
a large map (CoverageControl's worlds: 32 agents, 1024² cells) touch a small part of the grid
per step; when the marked tiles are too many (a cost model below) the full pass is cheaper.

Only Gaussian footprints take this path for now (the common case); others use the full pass.
"""

from __future__ import annotations

import math

import numpy as np

from .fieldpass import Tiles
from .grid import Grid
from .jit import nb

MAX_DIRTY = 0.9  # share of the tiles above which a full evaluation is always cheaper
# Costs on one core (measured with ``dfswarm bench``, Xeon): a splat's write of one agent·cell,
# the pass (zero, E, W, ρ, J) over one cell, and how much dearer a window's write is when it
# keeps to the marked tiles. With d the share of tiles marked, a step recomputes d of the
# pass and re-splats about d of the windows: worth it while d < (S + P) / (k S + P).
SPLAT_CELL_S = 0.45e-9
PASS_CELL_S = 3.0e-9
MASKED_SPLAT = 1.8


def dirty_tiles(
    grid: Grid,
    tiles: Tiles,
    reach: np.ndarray,
    before: tuple[np.ndarray, np.ndarray],
    after: tuple[np.ndarray, np.ndarray],
    splat_cells: float,
) -> np.ndarray | None:
    """The tiles where D may differ between two poses of the swarm (booleans, ``tiles.nt``),
    or None when a full evaluation is cheaper. ``reach``: per agent, the largest support
    radius of its DFs (0: it carries none); ``splat_cells``: agent·cells of a full splat."""
    (p0, t0), (p1, t1) = before, after
    mask = np.zeros(tiles.nt, dtype=np.bool_)
    (x0, y0), ts = grid.origin, tiles.size
    ok = _mark_moved(mask, reach, p0, t0, p1, t1, x0, y0, grid.dx, grid.dy, ts)
    S, P = SPLAT_CELL_S * splat_cells, PASS_CELL_S * grid.size
    worth = min(MAX_DIRTY, (S + P) / (MASKED_SPLAT * S + P))
    if not ok or np.count_nonzero(mask) > worth * tiles.total:
        return None
    return mask


@nb.njit(cache=True, nogil=True)
def _mark_moved(mask, reach, p0, t0, p1, t1, x0, y0, dx, dy, ts):
    """Mark the tiles that the windows (old and new) of every moved agent reach, with a margin
    of a cell or two (the kernels' own tests decide inside it): the tiles of the window's box
    whose nearest cell centre is within the support. False if a pose is not finite."""
    nx, ny = mask.shape[0] * ts, mask.shape[1] * ts
    for a in range(reach.shape[0]):
        r = reach[a]
        if r <= 0.0 or (p0[a, 0] == p1[a, 0] and p0[a, 1] == p1[a, 1] and t0[a] == t1[a]):
            continue
        for k in range(2):
            px, py = (p0[a, 0], p0[a, 1]) if k == 0 else (p1[a, 0], p1[a, 1])
            lo_x = math.floor((px - r - x0) / dx) - 1
            hi_x = math.ceil((px + r - x0) / dx) + 1
            lo_y = math.floor((py - r - y0) / dy) - 1
            hi_y = math.ceil((py + r - y0) / dy) + 1
            if not (math.isfinite(lo_x) and math.isfinite(hi_x)
                    and math.isfinite(lo_y) and math.isfinite(hi_y)):  # fmt: skip
                return False
            i0 = int(min(max(lo_x, 0.0), nx - 1.0)) // ts
            i1 = int(min(max(hi_x, 0.0), nx - 1.0)) // ts
            j0 = int(min(max(lo_y, 0.0), ny - 1.0)) // ts
            j1 = int(min(max(hi_y, 0.0), ny - 1.0)) // ts
            lim = (r + 2.0 * max(dx, dy)) ** 2  # the window is a disc: skip its box's corners
            for u in range(i0, i1 + 1):
                cx = min(max(px, x0 + u * ts * dx), x0 + ((u + 1) * ts - 1) * dx) - px
                for v in range(j0, j1 + 1):
                    cy = min(max(py, y0 + v * ts * dy), y0 + ((v + 1) * ts - 1) * dy) - py
                    if cx * cx + cy * cy <= lim:
                        mask[u, v] = True
    return True


@nb.njit(cache=True, nogil=True)
def zero_tiles(out, mask, ts):
    """out = 0 on the cells of the marked tiles."""
    nx, ny = out.shape
    for a in range(mask.shape[0]):
        for b in range(mask.shape[1]):
            if mask[a, b]:
                for i in range(a * ts, min(nx, (a + 1) * ts)):
                    for j in range(b * ts, min(ny, (b + 1) * ts)):
                        out[i, nb.uint64(j)] = 0.0
