"""What a plug-in of the time loop may read of the simulator: a narrow, read-only context.

A safety filter is called as ``filter(context, state, u) -> u`` and a probe as
``probe(context, state, evaluation) -> value``; neither gets the :class:`Simulator` itself
(which they could edit, and which would tie them to the loop's internals). The context holds
the grid, the step and each group's vehicle model, as they are at that step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..core.grid import Grid

if TYPE_CHECKING:
    from .dynamics import Vehicle
    from .state import SimState


@dataclass(frozen=True, eq=False)
class Context:
    """The simulator, as its plug-ins see it."""

    grid: Grid
    dt: float  # s, the integration step
    vehicles: Sequence[Vehicle]  # per group (state.group indexes it)


class SafetyFilterLike(Protocol):
    """A safety filter: the commands ``u`` (n, 2) of every agent, made safe. It must return a
    new finite array of the same shape, leave the inactive agents' rows as they are and not
    change its inputs (:func:`dfswarm.testing.check_safety_filter`); it may declare
    ``probes`` (name → probe) that the recorder then keeps."""

    def __call__(self, ctx: Context, state: SimState, u: np.ndarray, /) -> np.ndarray: ...


# a per-sample quantity the recorder keeps: one row per agent, or a number
Probe = Callable[[Context, "SimState", Any], Any]
