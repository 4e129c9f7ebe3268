"""The fast backend's path for footprints without a compiled kernel (a user's shape): the
footprint's own ``evaluate``, in NumPy, over each agent's window only (the cells within its
support, or within the neighbourhood R for C_i^R), O(N·k²) like the kernels.

Outside its ``support`` a footprint must be zero with zero derivatives (the contract of
:class:`dfswarm.core.footprints.Footprint`); then these sums are the reference backend's
dense sums restricted to the cells that hold a term, equal up to rounding.
:func:`dfswarm.testing.check_footprint` compares the two.
"""

from __future__ import annotations

import numpy as np

from .footprints import Footprint
from .grid import Grid


def splat(fp: Footprint, grid: Grid, mesh, pos: np.ndarray, th: np.ndarray, out: np.ndarray):
    """out += Σ_i D_i over each agent's window."""
    X, Y = mesh
    supp = float(fp.support)
    for p, a in zip(pos, th, strict=True):
        sl = grid.window((float(p[0]), float(p[1])), supp)
        out[sl] += fp.evaluate(X[sl] - p[0], Y[sl] - p[1], float(a))[0]
    return out


def local(
    fp: Footprint, grid: Grid, mesh, pos: np.ndarray, th: np.ndarray, W, E, radius: float
) -> np.ndarray:
    """(n, 5) rows (Σ ∂D/∂p·W, Σ ∂D/∂θ·W, Σ D, Σ_{|q−p|≤R} (E + D)) as
    :func:`dfswarm.core.kernels.local` gives them (area factors by the caller)."""
    X, Y = mesh
    out = np.zeros((len(pos), 5))
    reach = max(float(fp.support), float(radius))
    r2 = float(radius) * float(radius)
    for a, (p, h) in enumerate(zip(pos, th, strict=True)):
        sl = grid.window((float(p[0]), float(p[1])), reach)
        ox, oy = X[sl] - p[0], Y[sl] - p[1]
        v, dx, dy, dt = fp.evaluate(ox, oy, float(h))
        w = W[sl]
        out[a, 0] = np.sum(dx * w)
        out[a, 1] = np.sum(dy * w)
        out[a, 2] = np.sum(dt * w)
        out[a, 3] = np.sum(v)
        if radius > 0:
            out[a, 4] = np.sum(np.where(ox * ox + oy * oy <= r2, E[sl] + v, 0.0))
    return out
