"""The compiled −∂J/∂z of round and square cameras (and disks flown at altitude): for each
agent, Σ_q ∂D/∂z · W over its window, with ∂D/∂z = (d ln m/dz)·D + (1/z)·∂D/∂ln s as
:meth:`dfswarm.core.altitude.AltitudeFootprint.dz_from` gives it for those shapes:

* disk ``a·clip((r − d)/w + ½, 0, 1)``: ∂D/∂ln r = a·r/w on the ramp |d − r| < w/2;
* square ``a·fx·fy``: ∂D/∂ln h = h·a·(gx·fy + fx·gy) with g = 1/w on each axis's ramp.

The same arithmetic as the NumPy path (tests/test_aerial.py compares them); other shapes
(Gaussian, raster) take that path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .jit import nb

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_JIT)
def _ramp(t):
    return min(1.0, max(0.0, t))


@nb.njit(**_JIT)
def dz_sums(square, prm, pos, x0, y0, dx, dy, W, out):  # pragma: no cover - compiled
    """out[i] += Σ ∂D_i/∂z · W over agent i's window. ``prm`` rows: (amplitude, radius or half
    side, edge, support, d ln m/dz, 1/z) per agent; ``square``: the members are squares."""
    nx, ny = W.shape
    for i in range(pos.shape[0]):
        a, r, w, supp, dlnm, inv_z = (
            prm[i, 0],
            prm[i, 1],
            prm[i, 2],
            prm[i, 3],
            prm[i, 4],
            prm[i, 5],
        )
        px, py = pos[i, 0], pos[i, 1]
        i0 = max(0, int(np.floor((px - supp - x0) / dx)))
        i1 = min(nx, int(np.ceil((px + supp - x0) / dx)) + 1)
        j0 = max(0, int(np.floor((py - supp - y0) / dy)))
        j1 = min(ny, int(np.ceil((py + supp - y0) / dy)) + 1)
        acc = 0.0
        for ii in range(i0, i1):
            ox = x0 + ii * dx - px  # x0, y0: the first cell's centre (Grid.origin)
            for jj in range(j0, j1):
                wq = W[ii, jj]
                if wq == 0.0:
                    continue
                oy = y0 + jj * dy - py
                if square:
                    ax, ay = abs(ox), abs(oy)
                    fx = _ramp((r - ax) / w + 0.5)
                    fy = _ramp((r - ay) / w + 0.5)
                    gx = 1.0 / w if abs(ax - r) < 0.5 * w else 0.0
                    gy = 1.0 / w if abs(ay - r) < 0.5 * w else 0.0
                    v = a * fx * fy
                    dls = r * a * (gx * fy + fx * gy)
                else:
                    d = np.hypot(ox, oy)
                    v = a * _ramp((r - d) / w + 0.5)
                    dls = a * r / w if (abs(d - r) < 0.5 * w and d > 0.0) else 0.0
                acc += (dlnm * v + inv_z * dls) * wq
        out[i] += acc
