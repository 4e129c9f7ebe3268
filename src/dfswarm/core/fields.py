"""What a law may read at one instant: the :class:`Fields` protocol.

Two implementations: :class:`dfswarm.core.engine.FieldState` (global knowledge: every agent
knows the error E) and :class:`dfswarm.sim.informed.InformedFields` (decentralised
knowledge: agent i acts on its own estimate Ê_i). A law typed against ``Fields`` runs under
both; mypy checks that both implement it, and :func:`dfswarm.testing.check_law` runs a law
under both.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from .binding import Local
    from .engine import Engine


class Fields(Protocol):
    """The laws' view of one instant (per task k where a list is indexed)."""

    @property
    def engine(self) -> Engine:
        """The grid, tasks, bound groups and mesh (``engine.grid``, ``.tasks``, ``.groups``)."""
        ...

    @property
    def positions(self) -> np.ndarray:
        """(n, 2) every agent's true position. An agent knows its own; under decentralised
        knowledge the others' reach it only through ``local``/``potential`` (its estimate):
        a law that reads other agents' rows here (Lloyd's cells, the assignment) uses more
        than the agents know."""
        ...

    @property
    def headings(self) -> np.ndarray:
        """(n,) headings (rad)."""
        ...

    @property
    def time(self) -> float:
        """The mission time of this instant (s)."""
        ...

    @property
    def desired(self) -> Sequence[np.ndarray]:
        """D*_k on the grid: mission knowledge, known exactly by every agent."""
        ...

    @property
    def error(self) -> Sequence[np.ndarray] | None:
        """E_k = D*_k − D_k, or None where each agent acts on its own estimate (no global E:
        a law that needs it declares ``requires_global()``)."""
        ...

    @property
    def descent_optional(self) -> bool:
        """True when ``local(..., descent=False)`` is cheaper than ``local(...)``."""
        ...

    def local(self, agents: np.ndarray, radius: float = 0.0, descent: bool = True) -> Local:
        """−∂J/∂p, −∂J/∂θ, ∫D_i and C_i^R (R = ``radius``; 0 skips C) of the agents, each on
        what it knows; ``descent=False`` may leave −∂J/∂p out (zeros)."""
        ...

    def potential(self, agents: np.ndarray, gamma_pf: float, gamma_d: float) -> np.ndarray:
        """(n, 2) Σ_k ω_ik ∫ K(q − p_i) max(0, E_k) σ_k dq (Eq. 15 with β = 1), each agent on
        what it knows."""
        ...
