"""What the classical baselines share: the mission's demand density read off the fields."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import BASELINE

if TYPE_CHECKING:
    from ...core.fields import Fields

DENSITIES = ("desired", "error")


def demand(field: Fields, kind: str = "desired") -> np.ndarray:
    """φ = Σ_k w_k D*_k (``"desired"``) or Σ_k w_k max(0, E_k) (``"error"``) on the grid.

    ``"error"`` needs global fields (``field.error`` is None when each agent acts on its own
    estimate; the simulator refuses such a mission before it starts: ``requires_global``)."""
    tasks = field.engine.tasks
    if kind == "desired":
        src = field.desired
    elif field.error is None:
        raise ValueError(
            "the error density max(0, E) needs global knowledge: each agent here acts on its "
            "own estimate (use lloyd_density = 'desired', or communication.knowledge = 'global')"
        )
    else:
        src = field.error
    phi = None  # the first term is the sum so far (0 + t = t): one pass less on a big grid
    for task, f in zip(tasks, src, strict=True):
        if task.weight > 0:
            term = task.weight * (f if kind == "desired" else np.maximum(f, 0.0))
            phi = term if phi is None else np.add(phi, term, out=phi)
    return np.zeros(field.engine.grid.shape) if phi is None else phi


def baseline_modes(n: int) -> np.ndarray:
    """``n`` agents' modes, all ``baseline`` (the classical laws' mode)."""
    return np.full(n, BASELINE, dtype=np.int8)
