"""Goals for the assignment law when the mission has no point targets: spread over the demand.

A greedy matching pursuit of the cost J = ∫ max(0, E)² (Eq. 7, σ = 1). With L the demand left
(φ = Σ_k w_k D*_k minus the footprints already placed), agent after agent the goal is the cell q
where the agent's DF K_q overlaps the most of it, Σ_cells max(0, L)·K_q: the first-order fall
of Σ max(0, L)² from placing the agent there (2w Σ max(0, L) K_q − w² Σ K_q², w its task's
weight; the exact fall where L ≥ w K_q). Its footprint is then taken off L. Picking stops when
no footprint would touch any demand left (the agents left over keep their place).

The earlier rule took the highest remaining cell: after the first footprint came off the
tallest feature, the ring left around it was still the highest, and goals stacked there. The
correlation sees a footprint's worth of demand, so the next goal goes to the next feature: on
CoverageControl's 1024² world (32 features, 32 robots, seed 0) the final locational cost ends
at the start's (2.06e9) instead of 58 % above it, and J below the switching law's
(docs/guide/baselines.md).

The correlation max(0, L) ⋆ K is one FFT of the grid (``scipy.signal.fftconvolve``); after each
pick only its change, (change of max(0, L)) ⋆ K within two footprint radii, is added, by a small
FFT with K's spectrum kept.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .baseline import demand

if TYPE_CHECKING:
    from ...core.fields import Fields
    from ...core.footprints import Footprint


_RESIDUE = 1e-9  # a correlation below this share of the first pick's counts as none


class _Kernel:
    """One footprint on the grid's cells, centred: K (2r+1, 2s+1); its correlation map with
    max(0, L) on the grid, with each row's maximum (a pick then scans rows, not cells)."""

    def __init__(self, fp: Footprint, dx: float, dy: float) -> None:
        f = fp.resolve(min(dx, dy))
        self.r = max(0, int(np.ceil(f.support / dx)))
        self.s = max(0, int(np.ceil(f.support / dy)))
        ox = dx * np.arange(-self.r, self.r + 1)
        oy = dy * np.arange(-self.s, self.s + 1)
        self.K = np.asarray(f.evaluate(ox[:, None], oy[None, :])[0], float)
        self.corr = np.empty((0, 0))
        self.rowmax = np.empty(0)
        self._spectra: dict[tuple[int, int], tuple[tuple[int, int], np.ndarray]] = {}

    def start(self, positive_left: np.ndarray, inner: tuple[slice, slice]) -> None:
        from scipy.signal import fftconvolve

        self.corr = fftconvolve(positive_left, self.K[::-1, ::-1], mode="same")[inner].copy()
        self.rowmax = self.corr.max(axis=1)

    def add(self, change: np.ndarray, i: int, j: int) -> None:
        """corr += change ⋆ K, for a ``change`` of max(0, L) centred on cell (i, j)."""
        from scipy.fft import irfft2, next_fast_len, rfft2

        hr, hs = change.shape[0] // 2 + self.r, change.shape[1] // 2 + self.s
        key = change.shape
        if key not in self._spectra:
            shape = (next_fast_len(2 * hr + 1, real=True), next_fast_len(2 * hs + 1, real=True))
            self._spectra[key] = (shape, rfft2(self.K[::-1, ::-1], shape))
        shape, spec = self._spectra[key]
        full = irfft2(rfft2(change, shape) * spec, shape)[: 2 * hr + 1, : 2 * hs + 1]
        nx, ny = self.corr.shape
        i0, i1, j0, j1 = max(0, i - hr), min(nx, i + hr + 1), max(0, j - hs), min(ny, j + hs + 1)
        self.corr[i0:i1, j0:j1] += full[i0 - i + hr : i1 - i + hr, j0 - j + hs : j1 - j + hs]
        self.rowmax[i0:i1] = self.corr[i0:i1].max(axis=1)

    def best(self) -> tuple[int, int]:
        """The cell of largest correlation (the first in row-major order on ties)."""
        i = int(np.argmax(self.rowmax))
        return i, int(np.argmax(self.corr[i]))


def demand_goals(field: Fields, agents: np.ndarray) -> np.ndarray:
    """One goal per agent in ``agents``' order (fewer when no footprint would touch any demand
    left), (m, 2)."""
    eng = field.engine
    g = eng.grid
    fp_of: dict[int, tuple[Any, float]] = {}
    for grp in eng.groups:  # an agent's DF for the first task it serves that counts in J
        w = eng.tasks[grp.task].weight
        for a in grp.agents if w > 0 else ():
            fp_of.setdefault(int(a), (grp.footprint, w))
    kernels: dict[int, _Kernel] = {}
    for fp, _ in fp_of.values():
        if id(fp) not in kernels:
            kernels[id(fp)] = _Kernel(fp, g.dx, g.dy)
    if not kernels:
        return np.zeros((0, 2))
    pr = max(k.r for k in kernels.values())  # L padded by a footprint: a pick's window fits
    ps = max(k.s for k in kernels.values())
    left = np.zeros((g.nx + 2 * pr, g.ny + 2 * ps))
    inner = (slice(pr, pr + g.nx), slice(ps, ps + g.ny))
    left[inner] = demand(field, "desired")
    for k in kernels.values():
        k.start(np.maximum(left, 0.0), inner)
    # FFT round-off leaves ~1e-16 of the largest correlation where nothing is left
    floor = _RESIDUE * max(float(k.rowmax.max(initial=0.0)) for k in kernels.values())
    X, Y = eng.mesh()
    goals = []
    for a in np.asarray(agents).tolist():
        if int(a) not in fp_of:
            continue
        fp, w = fp_of[int(a)]
        k = kernels[id(fp)]
        i, j = k.best()
        if not k.corr[i, j] > floor:
            break  # no footprint would touch any demand left
        goals.append((X[i, j], Y[i, j]))
        win = (slice(i + pr - k.r, i + pr + k.r + 1), slice(j + ps - k.s, j + ps + k.s + 1))
        before = np.maximum(left[win], 0.0)
        left[win] -= w * k.K
        change = np.maximum(left[win], 0.0) - before
        for m in kernels.values():
            m.add(change, i, j)
    return np.array(goals, float).reshape(-1, 2)
