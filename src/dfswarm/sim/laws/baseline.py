"""What the classical baselines share: the mission's demand density read off the fields."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import BASELINE

if TYPE_CHECKING:
    from ...core.engine import FieldState

DENSITIES = ("desired", "error")


def demand(field: FieldState, kind: str = "desired") -> np.ndarray:
    """φ = Σ_k w_k D*_k (``"desired"``) or Σ_k w_k max(0, E_k) (``"error"``) on the grid."""
    tasks = field.engine.tasks
    src = field.desired if kind == "desired" else field.error
    phi = None  # the first term is the sum so far (0 + t = t): one pass less on a big grid
    for task, f in zip(tasks, src, strict=True):
        if task.weight > 0:
            term = task.weight * (f if kind == "desired" else np.maximum(f, 0.0))
            phi = term if phi is None else np.add(phi, term, out=phi)
    return np.zeros(field.engine.grid.shape) if phi is None else phi


def baseline_modes(n: int) -> np.ndarray:
    return np.full(n, BASELINE, dtype=np.int8)
