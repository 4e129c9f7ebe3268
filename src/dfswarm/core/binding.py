"""Who serves which task with which DF (a :class:`Slot`), and the per-agent integrals the
laws read (:class:`Local`). Light on purpose: the mission layer builds slots without loading
the compiled kernels."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .footprints import Footprint


@dataclass(frozen=True, eq=False)
class Slot:
    """Agent ``agent`` serves task ``task`` with DF ``footprint``; its command weight is ω."""

    agent: int
    task: int
    footprint: Footprint
    weight: float = 1.0


class Local(NamedTuple):
    """Per-agent integrals over the agent's own neighbourhood (combined over its tasks)."""

    descent: np.ndarray  # (n, 2): Σ_k ω_ik (−∂J_k/∂p_i)
    descent_heading: np.ndarray  # (n,): Σ_k ω_ik (−∂J_k/∂θ_i)
    capacity: np.ndarray  # (n,): Σ_k ω_ik ∫_Q D_i^k dq
    contribution: np.ndarray  # (n,): Σ_k ω_ik C_i^{R,k}
