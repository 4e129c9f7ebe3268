"""Optimal assignment with go-to-goal motion: the agents are matched to goals by the Hungarian
method (``scipy.optimize.linear_sum_assignment`` on the distance matrix, minimum total
distance), then each flies straight at its goal, u_i = k (g_i − p_i) clipped to
``assign_speed`` (and to the vehicle's speed limit by the vehicle).

Goals are the mission's active targets (followed if they move); a mission without targets
(regions, rasters) gets goals spread over its demand instead, one per agent, by a greedy
matching pursuit of J (:mod:`dfswarm.sim.laws.goals`). The matching is kept while the active
agents and the goal set stay the same and is recomputed on any change (an agent lost or
added, a target appearing or vanishing, an edit of the tasks).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...core.limits import GAIN, SPEED
from ...core.params import check_params, param
from .base import Gains
from .baseline import baseline_modes
from .goals import demand_goals

if TYPE_CHECKING:
    from ...core.fields import Fields


@dataclass(frozen=True)
class AssignmentState:
    """The assignment law's memory: the matching, the set it was made for, the goals."""

    mode: np.ndarray
    key: Any = None  # (active agents, goal set) the matching was made for
    goal_of: Mapping[int, int] = field(default_factory=dict)  # global agent -> goal index
    peaks: np.ndarray | None = None  # the goals when the mission has no targets


def optimal_assignment(positions: np.ndarray, goals: np.ndarray) -> dict[int, int]:
    """Row (agent) → column (goal) with minimum total Euclidean distance."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    if len(positions) == 0 or len(goals) == 0:
        return {}
    rows, cols = linear_sum_assignment(cdist(positions, goals))
    return {int(r): int(c) for r, c in zip(rows, cols, strict=True)}


def _targets(field: Fields) -> tuple[list[Any], np.ndarray]:
    """The active targets of every task with positive weight, and where they are now."""
    t = field.time
    live = [tg for task in field.engine.tasks if task.weight > 0 for tg in task.targets
            if tg.schedule.active(t)]  # fmt: skip
    pos = np.array([tg.position_at(t) for tg in live]).reshape(-1, 2)
    return live, pos


@dataclass(frozen=True)
class AssignmentLaw(Gains):
    """Optimal assignment (Hungarian matching, total distance) to the targets, then go-to-goal.

    Without targets, the goals spread over the demand: a greedy matching pursuit of J
    (:mod:`.goals`). The matching is redone when the agents or the goals change."""

    assign_gain: float = param(
        2.0, gt=0, doc="Assignment: go-to-goal gain towards the assigned goal [1/s].", limit=GAIN
    )
    assign_speed: float | None = param(
        None, gt=0, doc="Assignment: speed cap (default: the vehicle's) [length/s].", limit=SPEED
    )
    name: ClassVar[str] = "assignment"

    def __post_init__(self) -> None:
        check_params(self)

    def init(self, n: int) -> AssignmentState:
        """The initial state for ``n`` agents (every mode ``baseline``)."""
        return AssignmentState(baseline_modes(n))

    def step(
        self, state: AssignmentState, field: Fields, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, AssignmentState]:
        """One step of the law for ``agents`` (indices) on the field ``field``: returns their
        commands (n, 2), heading rates (n,) and the next state."""
        agents = np.asarray(agents)
        p = field.positions[agents]
        live, goals = _targets(field)
        key = (tuple(agents.tolist()), tuple(id(tg) for tg in live),
               tuple(id(t) for t in field.engine.tasks))  # fmt: skip
        peaks = state.peaks
        goal_of = state.goal_of
        if key != state.key:  # an event changed who or what: match again
            if not live:
                peaks = demand_goals(field, agents)
            match = optimal_assignment(p, goals if live or peaks is None else peaks)
            goal_of = {int(agents[r]): c for r, c in match.items()}
        if not live and peaks is not None:
            goals = peaks
        u = np.zeros((len(agents), 2))
        for row, a in enumerate(agents.tolist()):
            if a in goal_of:
                u[row] = self.assign_gain * (goals[goal_of[a]] - p[row])
        if self.assign_speed is not None:
            norm = np.hypot(u[:, 0], u[:, 1])
            # the cap only where it binds: an agent on its goal (norm 0) must not overflow
            cap = np.divide(self.assign_speed, norm, out=np.ones_like(norm),
                            where=norm > self.assign_speed)  # fmt: skip
            u *= cap[:, None]
        new = AssignmentState(baseline_modes(len(agents)), key, goal_of, peaks)
        return u, np.zeros(len(agents)), new
