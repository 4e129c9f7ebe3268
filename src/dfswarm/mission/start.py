"""The check a mission gets once its fields exist, before its first step: a cost that cannot
guide anyone at t = 0 is refused like any bad input.

The file's numbers can each be in bounds and still make max(0, E)^p underflow to 0 on every
cell where demand is uncovered (a high ``penalty_power`` over small errors): J(0) = 0, every
command is 0, and the run would "succeed" with agents that never move. Only the fields at
t = 0 tell, so this runs on a built :class:`~dfswarm.sim.simulator.Simulator` (one evaluation,
which the run's first step then reuses).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .load import ScenarioError

if TYPE_CHECKING:
    from ..sim.simulator import Simulator


def check_start(sim: Simulator) -> None:
    """Raise :class:`ScenarioError` when J(0) is not finite, or is 0 (or its per-task part
    underflows) while some task still has uncovered demand where it counts (E > 0, σ > 0)."""
    from ..sim.simulator import SimulationError

    sc = sim.scenario
    multi = len(sim.tasks) > 1
    try:
        ev = sim.evaluate(sim.reset())
    except SimulationError:
        raise ScenarioError(
            sc.source, "", "the cost is not finite at t = 0 (lower the target amplitudes, "
            "the region levels or penalty_power)"
        ) from None  # fmt: skip
    for k, task in enumerate(sim.tasks):
        key = f"tasks[{k}].penalty_power" if multi else "task.penalty_power"
        cost = float(ev.task_cost[k])
        if not math.isfinite(cost):
            raise ScenarioError(sc.source, key, "the cost is not finite at t = 0")
        if cost > 0 or task.weight == 0:
            continue
        error = np.asarray(ev.fields.error[k])
        sigma = sim.engine.sigma[k]
        uncovered = error > 0 if sigma is None else (error > 0) & (np.asarray(sigma) > 0)
        if np.any(uncovered):
            top = float(error[uncovered].max())
            p = task.penalty.power
            raise ScenarioError(
                sc.source,
                key,
                f"the cost vanishes at t = 0 although demand is uncovered: the error reaches "
                f"{top:.3g} and max(0, E)^{p:g} underflows to 0, so no agent would move "
                "(lower penalty_power or raise the target amplitudes)",
            )
