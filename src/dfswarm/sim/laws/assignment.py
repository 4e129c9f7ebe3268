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

from .base import check_gain
from .baseline import baseline_modes
from .goals import demand_goals

if TYPE_CHECKING:
    from ...core.engine import FieldState


@dataclass(frozen=True)
class AssignmentState:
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


def _targets(field: FieldState) -> tuple[list[Any], np.ndarray]:
    """The active targets of every task with positive weight, and where they are now."""
    t = field.time
    live = [tg for task in field.engine.tasks if task.weight > 0 for tg in task.targets
            if tg.schedule.active(t)]  # fmt: skip
    pos = np.array([tg.position_at(t) for tg in live]).reshape(-1, 2)
    return live, pos


@dataclass(frozen=True)
class AssignmentLaw:
    assign_gain: float = 2.0  # 1/s near the goal
    assign_speed: float | None = None  # m/s cap (None: the vehicle's limit only)
    name: ClassVar[str] = "assignment"

    def __post_init__(self) -> None:
        check_gain("assign_gain", self.assign_gain)
        if self.assign_speed is not None:
            check_gain("assign_speed", self.assign_speed)

    def gains(self) -> dict[str, float | None]:
        return {"assign_gain": self.assign_gain, "assign_speed": self.assign_speed}

    def init(self, n: int) -> AssignmentState:
        return AssignmentState(baseline_modes(n))

    def step(
        self, state: AssignmentState, field: FieldState, agents: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, AssignmentState]:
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
            u *= np.minimum(1.0, self.assign_speed / np.maximum(norm, 1e-300))[:, None]
        new = AssignmentState(baseline_modes(len(agents)), key, goal_of, peaks)
        return u, np.zeros(len(agents)), new
