"""A coarser grid for the potential field's per-agent corrections (opt-in, decentralised).

``[communication] accuracy`` trades the exactness of each agent's potential-field correction
(:func:`dfswarm.core.estimate.pf_correction`, the costly part of neighbors and gossip at
longer range) for speed: away from the agent the splats are summed, clamped and integrated on
a grid ``c`` times coarser in each axis (c² fewer cells), whose cells hold the block means of
the shared fields; the DFs themselves are kept (sampled at the coarse cells' centres), and so
are the integrals' units (a coarse cell weighs c² fine ones). The kernel is steep near the
agent (≈ 1/d² at the default γ_D), so the blocks nearest it are summed on the mission's grid
(:data:`dfswarm.sim.informed.NEAR_BLOCKS`). The shared part of every answer and the local
integrals (−∂J/∂p, C^R) stay exact.

``c`` is the largest factor at which the error is expected to stay under ``accuracy``. That
expectation is *measured*, not proven: on the paper's DF (a Gaussian of width σ cut at 2σ),
250 and 1,000 agents at ranges 1–4 (neighbors and gossip), the per-agent error of the
potential field stayed below 0.02·s/σ of the largest exact one in the swarm, and that of the
estimate's L1 error (the ``estimate_error`` probe) below ≈ 0.25·(s/σ)², for coarse cells of
side s; ``c`` takes the side where the latter is 2/3 of ``accuracy``: s ≤ σ·√(accuracy/0.4).
A disk or a raster has a sharp edge, whose cells are a fraction ≈ 2s/r of its area:
s ≤ r·accuracy/2. ``tests/test_comm_accuracy.py`` and
``benchmarks/bench_communication.py --accuracy`` check the error against the exact method.
"""

from __future__ import annotations

import math

import numpy as np

from .footprints import DISK, GAUSSIAN

GAUSS_ERROR = 0.4  # ≈ 0.25 / (2/3): the measured error coefficient over the margin kept


def coarsening(accuracy: float, kinds: np.ndarray, prms: np.ndarray, h: float) -> int:
    """The coarsening factor (≥ 1; 1: exact) for these footprints (the tables of
    :func:`dfswarm.core.estimate.footprint_tables`) on a grid of spacing ``h``."""
    if not accuracy > 0.0 or len(kinds) == 0:
        return 1
    side = math.inf  # the largest coarse cell side every footprint allows
    for kind, prm in zip(kinds, prms, strict=True):
        if kind == GAUSSIAN:
            side = min(side, prm[1] * math.sqrt(accuracy / GAUSS_ERROR))
        elif kind == DISK:
            side = min(side, prm[1] * accuracy / 2.0)
        else:  # a raster: its support as its size
            side = min(side, prm[3] * accuracy / 2.0)
    return max(1, math.floor(side / h * (1.0 + 1e-12)))  # (0.5 // 0.05 is 9.0)


def block_mean(field: np.ndarray, c: int) -> np.ndarray:
    """The mean of each c × c block of ``field`` (zero-padded to a multiple of c), C-ordered."""
    nx, ny = field.shape
    mx, my = -(-nx // c), -(-ny // c)
    pad = np.zeros((mx * c, my * c))
    pad[:nx, :ny] = field
    return np.ascontiguousarray(pad.reshape(mx, c, my, c).mean(axis=(1, 3)))


def coarse_frame(
    x0: float, y0: float, dx: float, dy: float, c: int
) -> tuple[float, float, float, float]:
    """(x0, y0, dx, dy) of the coarse grid: each coarse cell at the centre of its block."""
    return x0 + 0.5 * (c - 1) * dx, y0 + 0.5 * (c - 1) * dy, c * dx, c * dy
