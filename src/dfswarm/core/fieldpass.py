"""The per-task pass over the grid: E, J, f′(E)σΔA and max(0, E)σΔA.

E = D* − D can only be positive where D* > 0 (every DF is ≥ 0), so the penalty, its derivative
and the potential-field density are computed on the *need cells* {D* > 0} alone, in one
compiled loop; only E itself is a full-grid (vectorised) subtraction. With few agents these
passes, not the local kernels, are most of a step's cost.

Both passes run in parallel (:mod:`.jit`). J is summed in fixed chunks of :data:`CHUNK` need
cells, added in order, so it does not depend on the number of threads (and with at most
CHUNK need cells it is the plain serial sum).
"""

from __future__ import annotations

import numpy as np

from .jit import nb, njit_dual

CHUNK = 1 << 16


@njit_dual(cache=True, nogil=True)
def need_pass(idx, E, sigma, power, area, W, rho):
    """Over flat cells ``idx``: W = f′(E)σΔA, ρ = max(0, E)σΔA; returns J = Σ f(E)σΔA.

    f(t) = max(0, t)^power; ``sigma`` of size 0 means σ = 1. Arrays are flat views.
    """
    n = idx.shape[0]
    nch = max(1, (n + CHUNK - 1) // CHUNK)
    part = np.zeros(nch)
    for ch in nb.prange(nch):
        part[ch] = _need_chunk(idx, ch * CHUNK, min(n, (ch + 1) * CHUNK), E, sigma, power,
                               area, W, rho)  # fmt: skip
    J = 0.0
    for ch in range(nch):
        J += part[ch]
    return J


@nb.njit(cache=True, nogil=True)
def _need_chunk(idx, c0, c1, E, sigma, power, area, W, rho):
    weighted = sigma.size > 0
    J = 0.0
    for t in range(c0, c1):
        c = idx[t]
        e = E[c]
        if e > 0.0:
            s = sigma[c] * area if weighted else area
            if power == 2.0:
                J += e * e * s
                W[c] = 2.0 * e * s
            else:
                p = e ** (power - 1.0)
                J += p * e * s
                W[c] = power * p * s
            rho[c] = e * s
        else:
            W[c] = 0.0
            rho[c] = 0.0
    return J


@njit_dual(cache=True, nogil=True)
def subtract(a, b, out):
    """out = a − b for 2-D arrays, in parallel over rows."""
    for i in nb.prange(a.shape[0]):
        for j in range(a.shape[1]):
            out[i, j] = a[i, j] - b[i, j]


def error_fields(
    dstar: np.ndarray,
    current: np.ndarray,
    need: np.ndarray,
    sigma: np.ndarray | None,
    power: float,
    area: float,
    out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    stale: np.ndarray | None = None,
):
    """(E, W, ρ, J) for one task; ``need`` = flat indices of the cells where D* > 0.

    ``out`` reuses three arrays (W and ρ must be zero outside ``need`` and ``stale``, the
    need cells of their previous use), which avoids allocating and faulting in fresh pages
    every step.
    """
    if out is None:
        E, W, rho = np.subtract(dstar, current), np.zeros_like(dstar), np.zeros_like(dstar)
    else:
        E, W, rho = out
        subtract(dstar, current, E)
        if stale is not None:
            W.ravel()[stale] = 0.0
            rho.ravel()[stale] = 0.0
    s = np.empty(0) if sigma is None else np.ascontiguousarray(sigma, dtype=float).ravel()
    J = need_pass(need, E.ravel(), s, float(power), float(area), W.ravel(), rho.ravel())
    return E, W, rho, J
