"""Changes while running: agents added or lost, targets and regions moved, added or removed,
laws and gains changed, task maps changed. Each takes effect at the simulator's next
evaluation; every cache that depends on the change (D*, need cells, bound kernels, the cached
evaluation) is dropped.

Changes to agents return a new :class:`SimState` (agents live in the state); changes to the
mission (tasks, laws) change the simulator itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .state import SimState, Status

if TYPE_CHECKING:
    from ..core.footprints import Footprint
    from ..core.tasks import Region, Target, Task
    from .laws import Law


class MissionEdits:
    """Mixed into :class:`dfswarm.sim.simulator.Simulator`."""

    tasks: list[Task]
    laws: list[Law]
    groups: list
    vehicles: list
    version: int
    engine: Any
    scenario: Any
    knowledge: Any

    def _check_plugins(self) -> None:
        """Refuse what the simulator's knowledge model cannot serve (Simulator defines it)."""

    # ------------------------------------------------------------------ bookkeeping
    def _init_target_ids(self) -> None:
        """Stable ids for targets (per task, in order), kept when a target is moved, so that a
        recording keeps one column per target."""
        self.target_ids: list[list[int]] = []
        self._next_target_id = 0
        for task in self.tasks:
            ids = list(range(self._next_target_id, self._next_target_id + len(task.targets)))
            self._next_target_id += len(ids)
            self.target_ids.append(ids)

    def targets(self) -> list[tuple[int, int, Target]]:
        """(stable id, task index, target) of every target of every task."""
        return [
            (i, k, tg)
            for k, task in enumerate(self.tasks)
            for i, tg in zip(self.target_ids[k], task.targets, strict=True)
        ]

    def _task_index(self, task: int | str) -> int:
        if isinstance(task, str):
            names = [t.name for t in self.tasks]
            if task not in names:
                raise KeyError(f"task: no task named {task!r} (tasks: {', '.join(names)})")
            return names.index(task)
        if not 0 <= int(task) < len(self.tasks):
            raise KeyError(f"task: index {task} out of range ({len(self.tasks)} tasks)")
        return int(task)

    def _set_task(self, k: int, task: Task) -> None:
        self.tasks[k] = task
        self.engine.set_tasks(self.tasks)
        self.version += 1

    # ------------------------------------------------------------------ targets, regions
    def move_target(self, task: int | str, index: int, position: Sequence[float]) -> None:
        """Put target ``index`` of ``task`` at ``position``; a moving target stops there."""
        k = self._task_index(task)
        targets = list(self.tasks[k].targets)
        _check_index("target", index, len(targets))
        p = _point("position", position, self.scenario.grid)
        targets[index] = replace(targets[index], position=p, velocity=(0.0, 0.0),
                                 waypoints=None)  # fmt: skip
        self._set_task(k, replace(self.tasks[k], targets=tuple(targets)))

    def add_target(self, task: int | str, target: Target) -> int:
        """Add a target to ``task``; returns its index in the task."""
        k = self._task_index(task)
        _point("position", target.position_at(0.0), self.scenario.grid)
        self._set_task(k, replace(self.tasks[k], targets=(*self.tasks[k].targets, target)))
        self.target_ids[k].append(self._next_target_id)
        self._next_target_id += 1
        return len(self.tasks[k].targets) - 1

    def remove_target(self, task: int | str, index: int) -> None:
        k = self._task_index(task)
        targets = list(self.tasks[k].targets)
        _check_index("target", index, len(targets))
        del targets[index]
        del self.target_ids[k][index]
        self._set_task(k, replace(self.tasks[k], targets=tuple(targets)))

    def add_region(self, task: int | str, region: Region) -> int:
        """Add a region term to ``task``'s D*; returns its index in the task."""
        k = self._task_index(task)
        self._set_task(k, replace(self.tasks[k], regions=(*self.tasks[k].regions, region)))
        return len(self.tasks[k].regions) - 1

    def remove_region(self, task: int | str, index: int) -> None:
        k = self._task_index(task)
        regions = list(self.tasks[k].regions)
        _check_index("region", index, len(regions))
        del regions[index]
        self._set_task(k, replace(self.tasks[k], regions=tuple(regions)))

    # ------------------------------------------------------------------ laws
    def set_law(self, law: Law | str, group: int | None = None) -> None:
        """Give ``group`` (None: every group) another law, or a law by name with the group's
        gains. Its carried law state restarts."""
        from .scenario import resolve_law

        groups = range(len(self.laws)) if group is None else [_group_index(group, self.laws)]
        old = list(self.laws)
        for gi in groups:
            self.laws[gi] = resolve_law(law, self.laws[gi])
        try:
            self._check_plugins()
        except ValueError:
            self.laws[:] = old
            raise
        self.version += 1
        self._reset_law_states = set(groups)

    def set_gains(self, group: int | None = None, **gains: float) -> None:
        """Change gains (the ``[controller]`` keys) of ``group``'s law (None: every group)."""
        from .laws.base import build_law, law_settings

        groups = range(len(self.laws)) if group is None else [_group_index(group, self.laws)]
        for gi in groups:
            lw = self.laws[gi]
            self.laws[gi] = build_law(type(lw), {**law_settings(lw), **gains})
        self.version += 1

    def law_states_for(self, state: SimState) -> tuple[Any, ...]:
        """The state's law states, restarted for groups whose law changed since."""
        reset: set[int] = getattr(self, "_reset_law_states", set())
        if not reset:
            return state.law_states
        states = list(state.law_states)
        for gi in reset:
            states[gi] = self.laws[gi].init(int(np.sum(state.group == gi)))
        self._reset_law_states = set()
        return tuple(states)

    # ------------------------------------------------------------------ agents
    def add_agents(
        self,
        state: SimState,
        positions,
        *,
        footprint: Footprint | None = None,
        tasks: Mapping[str, Footprint] | None = None,
        law: Law | None = None,
        max_speed: float | None = None,
        headings=None,
        vehicle: Any = None,
        name: str = "",
    ) -> SimState:
        """Agents that join now, as a new group (DF ``footprint`` for a single-task mission,
        or ``tasks``: task name → DF); returns the state with them active."""
        from .dynamics import group_vehicle
        from .scenario import AgentGroup

        if (footprint is None) == (tasks is None):
            raise ValueError("add_agents: give either footprint or tasks")
        fps = footprint if footprint is not None else dict(tasks or {})
        pos = np.asarray(positions, dtype=float).reshape(-1, 2)
        for p in pos:
            _point("positions", p, self.scenario.grid)
        g = AgentGroup(pos, fps, law=law, max_speed=max_speed, headings=headings,
                       vehicle=vehicle, name=name)  # fmt: skip
        task0 = self.tasks[0].name
        self.knowledge.check([law or self.scenario.law], list(g.task_footprints(task0).values()))
        self.groups.append(g)
        self.laws.append(law or self.scenario.law)
        self.vehicles.append(group_vehicle(g))
        gi = len(self.groups) - 1
        m = len(g)
        return state.replace(
            positions=np.concatenate([state.positions, g.positions]),
            headings=np.concatenate([state.headings, g.headings]),
            velocities=np.concatenate([state.velocities, np.zeros((m, 2))]),
            status=np.concatenate([state.status, np.full(m, Status.ACTIVE, np.int8)]),
            group=np.concatenate([state.group, np.full(m, gi)]),
            taskmaps=state.taskmaps + tuple(g.task_footprints(task0) for _ in range(m)),
            primary=state.primary + (None,) * m,
            law_states=(*state.law_states, self.laws[gi].init(m)),
        )

    def lose_agents(self, state: SimState, agents: Sequence[int]) -> SimState:
        """Mark agents lost now (they stop where they are and leave every task)."""
        status = state.status.copy()
        for a in agents:
            _check_index("agent", int(a), len(status))
            if status[a] == Status.ACTIVE:
                status[a] = Status.LOST
        return state.replace(status=status)

    def set_task_map(
        self,
        state: SimState,
        agents: Sequence[int],
        tasks: Mapping[str, Footprint],
        primary: str | None = None,
    ) -> SimState:
        """Agents now serve ``tasks`` (task name → DF), moving for ``primary`` if given."""
        names = {t.name for t in self.tasks}
        unknown = sorted(set(tasks) - names)
        if unknown:
            raise KeyError(f"tasks: no task named {unknown[0]!r}")
        tm, pr = list(state.taskmaps), list(state.primary)
        for a in agents:
            _check_index("agent", int(a), len(tm))
            tm[a], pr[a] = dict(tasks), primary
        return state.replace(taskmaps=tuple(tm), primary=tuple(pr))


def _check_index(what: str, index: int, n: int) -> None:
    if not 0 <= int(index) < n:
        raise IndexError(f"{what}: index {index} out of range ({n} {what}s)")


def _group_index(group: int, laws: list) -> int:
    _check_index("group", group, len(laws))
    return int(group)


def _point(what: str, p, grid) -> tuple[float, float]:
    q = np.asarray(p, dtype=float).reshape(-1)
    if q.shape != (2,) or not np.isfinite(q).all():
        raise ValueError(f"{what}: expected a finite (x, y) pair (got {p!r})")
    (x0, x1), (y0, y1) = grid.bounds
    if not (x0 <= q[0] <= x1 and y0 <= q[1] <= y1):
        raise ValueError(f"{what}: ({q[0]:g}, {q[1]:g}) is outside the domain")
    return float(q[0]), float(q[1])
