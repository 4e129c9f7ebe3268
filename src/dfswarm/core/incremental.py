"""Incremental evaluation: from one instant to the next, recompute only where D can change.

Between two evaluations with the same agents, tasks and static D*, D changes only inside the
windows of the agents that moved (old and new), so only the grid's tiles that those windows
reach (:mod:`.fieldpass`) are recomputed: zeroed, every agent reaching them splatted again
(:func:`dfswarm.core.splat.splat_tiles`, same order and operations as a full splat), then
E, W, ρ and the tiles' shares of J. A cell's value is a fixed sum in a fixed order, so the
result is bit-identical to a full evaluation (a test checks it on random moves). Few agents on
a large map (CoverageControl's worlds: 32 agents, 1024² cells) touch a small part of the grid
per step; when the marked tiles exceed :data:`MAX_DIRTY` of them the full pass is cheaper.

Only Gaussian footprints take this path for now (the common case); others use the full pass.
"""

from __future__ import annotations

import numpy as np

from .fieldpass import Tiles
from .grid import Grid
from .jit import nb

MAX_DIRTY = 0.7  # share of the tiles above which a full evaluation is cheaper (measured)


def dirty_tiles(
    grid: Grid,
    tiles: Tiles,
    windows: list[tuple[np.ndarray, float]],
    before: tuple[np.ndarray, np.ndarray],
    after: tuple[np.ndarray, np.ndarray],
) -> np.ndarray | None:
    """The tiles where D may differ between two poses of the swarm (booleans, ``tiles.nt``),
    or None when a full evaluation is cheaper. ``windows``: per footprint group, its agents'
    indices and the support radius of its DF."""
    (p0, t0), (p1, t1) = before, after
    moved = np.flatnonzero((p0 != p1).any(axis=1) | (t0 != t1))
    mask = np.zeros(tiles.nt, dtype=np.bool_)
    if moved.size == 0:
        return mask
    is_moved = np.zeros(len(p1), dtype=np.bool_)
    is_moved[moved] = True
    (x0, y0), h = grid.origin, (grid.dx, grid.dy)
    for agents, reach in windows:
        a = agents[is_moved[agents]]
        for p in (p0[a], p1[a]):
            # a margin of one cell on each side: the kernels' own span test decides inside it
            lo_x = np.floor((p[:, 0] - reach - x0) / h[0]) - 1
            hi_x = np.ceil((p[:, 0] + reach - x0) / h[0]) + 1
            lo_y = np.floor((p[:, 1] - reach - y0) / h[1]) - 1
            hi_y = np.ceil((p[:, 1] + reach - y0) / h[1]) + 1
            box = np.column_stack([lo_x, hi_x, lo_y, hi_y])
            if not np.isfinite(box).all():
                return None
            _mark(mask, box, grid.nx, grid.ny, tiles.size)
    if mask.sum() > MAX_DIRTY * tiles.count:
        return None
    return mask


@nb.njit(cache=True, nogil=True)
def _mark(mask, box, nx, ny, ts):
    """Mark the tiles that the cell boxes [lo_x, hi_x] × [lo_y, hi_y] (clipped) reach."""
    for r in range(box.shape[0]):
        i0 = int(min(max(box[r, 0], 0.0), nx - 1.0)) // ts
        i1 = int(min(max(box[r, 1], 0.0), nx - 1.0)) // ts
        j0 = int(min(max(box[r, 2], 0.0), ny - 1.0)) // ts
        j1 = int(min(max(box[r, 3], 0.0), ny - 1.0)) // ts
        for a in range(i0, i1 + 1):
            for b in range(j0, j1 + 1):
                mask[a, b] = True


@nb.njit(cache=True, nogil=True)
def zero_tiles(out, mask, ts):
    """out = 0 on the cells of the marked tiles."""
    nx, ny = out.shape
    for a in range(mask.shape[0]):
        for b in range(mask.shape[1]):
            if mask[a, b]:
                for i in range(a * ts, min(nx, (a + 1) * ts)):
                    for j in range(b * ts, min(ny, (b + 1) * ts)):
                        out[i, j] = 0.0
