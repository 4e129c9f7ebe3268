"""Measurements on a finished run that the paper's claims and figures are checked with.

Definitions (also in :mod:`dfswarm.paper.reproduce` and the report): a target is *covered* when
the final error near it is at most ``COVER_TOL`` of its DF's peak.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..sim.laws import POTENTIAL

if TYPE_CHECKING:
    from ..sim.result import Result

COVER_TOL = 0.05


def task_targets(result: Result):
    """(task index, Target) of every target, in the order of ``result.target_positions``."""
    return [(k, tg) for k, task in enumerate(result.scenario.tasks) for tg in task.targets]


def target_positions(result: Result) -> np.ndarray:
    """Every target's position at the end of the run, (W, 2)."""
    t = float(result.time[-1])
    return np.array([tg.position_at(t) for _, tg in task_targets(result)]).reshape(-1, 2)


def target_errors(result: Result) -> np.ndarray:
    """For each target: max of the final E over |q − w| < R, as a fraction of its DF's peak."""
    g = result.scenario.grid
    X, Y = g.mesh()
    out = []
    for (k, tg), w in zip(task_targets(result), target_positions(result), strict=True):
        R = tg.footprint.support
        near = (X - w[0]) ** 2 + (Y - w[1]) ** 2 < R * R
        out.append(float(result.final_error[k][near].max()) / tg.footprint.peak)
    return np.array(out)


def covered(result: Result) -> np.ndarray:
    """Which targets are covered at the end (see the module docstring)."""
    return target_errors(result) <= COVER_TOL


def nearest_targets(result: Result, sample: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Each agent's nearest target at a recorded sample: (index, distance)."""
    d = np.linalg.norm(result.positions[sample][:, None] - target_positions(result)[None], axis=2)
    j = d.argmin(axis=1)
    return j, d[np.arange(len(j)), j]


def agent_footprint(result: Result, agent: int):
    sc = result.scenario
    group = sc.all_groups()[int(sc.group_of()[agent])]
    return group.task_footprints(sc.tasks[0].name)[sc.tasks[0].name]


def region_clearance(result: Result, agent: int) -> float:
    """Initial distance from the agent's DF edge to the nearest cell where D* > 0 (< 0: overlap)."""
    g = result.scenario.grid
    X, Y = g.mesh()
    need = result.final_desired[0] > 0
    p = result.positions[0, agent]
    d = np.sqrt((X[need] - p[0]) ** 2 + (Y[need] - p[1]) ** 2).min()
    return float(d - agent_footprint(result, agent).support)


def inside_need(result: Result, point: np.ndarray) -> bool:
    """Whether D* > 0 at the grid cell containing ``point``."""
    g = result.scenario.grid
    i = int(np.clip((point[0] - g.bounds[0][0]) // g.dx, 0, g.nx - 1))
    j = int(np.clip((point[1] - g.bounds[1][0]) // g.dy, 0, g.ny - 1))
    return bool(result.final_desired[0][i, j] > 0)


def far_agents(result: Result) -> list[int]:
    """Agents whose DF does not reach the region at the start."""
    return [a for a in range(result.positions.shape[1]) if region_clearance(result, a) > 0]


def plateau(result: Result) -> tuple[float, float, float, int] | None:
    """The longest stretch with exactly one agent on the potential field and a flat cost
    (within 3 % of its first value): (start, end, median cost, agent), or None."""
    one = (result.mode == POTENTIAL).sum(axis=1) == 1
    best = None
    i, T = 0, len(one)
    while i < T:
        if not one[i]:
            i += 1
            continue
        j = i
        while (
            j + 1 < T
            and one[j + 1]
            and abs(result.cost[j + 1] - result.cost[i]) <= 0.03 * result.cost[i]
        ):
            j += 1
        if best is None or result.time[j] - result.time[i] > best[1] - best[0]:
            agent = int(np.flatnonzero(result.mode[i] == POTENTIAL)[0])
            level = float(np.median(result.cost[i : j + 1]))
            best = (float(result.time[i]), float(result.time[j]), level, agent)
        i = j + 1
    return best


def detour(result: Result, within: float = 10.0) -> tuple[float, int, int, int, float]:
    """An agent that first heads for a target another agent ends on, then turns away: the
    largest early approach (d(0) − d_min, d_min reached within ``within`` s while that target
    is nearer than the agent's own final one, and left by 2 or more afterwards), with
    (agent, target, final holder, time of the closest approach). Zeros and −1 when none."""
    W = target_positions(result)
    d = np.linalg.norm(result.positions[:, :, None] - W[None, None], axis=3)  # (T, N, W)
    early = np.flatnonzero(result.time <= within)
    final, _ = nearest_targets(result)
    best = (0.0, -1, -1, -1, 0.0)
    for a in range(d.shape[1]):
        for w in range(d.shape[2]):
            holders = np.flatnonzero(final == w)
            if w == final[a] or holders.size == 0:
                continue
            k = int(early[np.argmin(d[early, a, w])])
            heading = d[k, a, w] < d[k, a, final[a]] and d[-1, a, w] - d[k, a, w] >= 2.0
            gain = float(d[0, a, w] - d[k, a, w])
            if heading and gain > best[0]:
                best = (gain, a, w, int(holders[0]), float(result.time[k]))
    return best


def per_target(result: Result, radius: float) -> np.ndarray:
    """How many agents end within ``radius`` of each target (counting each at its nearest)."""
    j, d = nearest_targets(result)
    return np.bincount(j[d <= radius], minlength=len(target_positions(result)))
