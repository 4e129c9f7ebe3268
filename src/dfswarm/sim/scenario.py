"""A mission in Python: domain, tasks, agent groups, control law, events and run settings.

A :class:`Scenario` reads as plainly as its TOML file (see :mod:`dfswarm.schema`): the loader
is a thin layer that builds these objects. Agents are numbered in the order their groups are
given (then agents added by events, in event order); every per-agent array uses that order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.binding import Local, Slot
from ..core.footprints import Footprint
from ..core.grid import Grid
from ..core.tasks import Task
from .information import Communication
from .laws import Law, SwitchingLaw, law_settings, make_law

if TYPE_CHECKING:
    from ..core.engine import Engine, FieldState


@dataclass(frozen=True, eq=False)
class AgentGroup:
    """Agents that share DFs, gains and a speed limit.

    ``footprints`` maps each task the group serves to its DF for that task (a single-task
    mission may pass one Footprint). How an agent's per-task commands combine: by default each
    task k contributes with its mission weight w_k (so the gradient law descends the mission
    cost J = Σ w_k J_k); ``primary`` makes the agent move for that task alone while its DFs
    still count in every task it serves (multitasking, optimised for one task, Section 3);
    ``weights`` sets the per-task command weights explicitly.
    """

    positions: np.ndarray
    footprints: Mapping[str, Footprint] | Footprint
    law: Law | None = None
    max_speed: float | None = None
    headings: np.ndarray | None = None
    primary: str | None = None
    weights: Mapping[str, float] | None = None
    name: str = ""
    vehicle: Any = None  # a dfswarm.sim.dynamics vehicle model; None: single integrator
    altitudes: np.ndarray | None = None  # (n,) initial altitudes above take-off; None: planar
    altitude_limits: Any = None  # a dfswarm.sim.altitude.AltitudeLimits; None: unbounded
    altitude_gain: float | None = None  # gain of the altitude descent (None: the law's α)

    def __post_init__(self) -> None:
        p = np.asarray(self.positions, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            raise ValueError("an agent group needs at least one position")
        object.__setattr__(self, "positions", p)
        h = np.zeros(len(p)) if self.headings is None else np.asarray(self.headings, float)
        if h.size not in (1, len(p)):
            raise ValueError(f"headings must be one number or one per agent (got {h.size})")
        object.__setattr__(self, "headings", np.broadcast_to(h.reshape(-1), (len(p),)).copy())
        if self.max_speed is not None and not (self.max_speed > 0):
            raise ValueError(f"max_speed must be > 0 (got {self.max_speed})")
        if self.altitudes is not None:
            z = np.asarray(self.altitudes, dtype=float).reshape(-1)
            if z.size not in (1, len(p)):
                raise ValueError(f"altitudes must be one number or one per agent (got {z.size})")
            if not (np.isfinite(z).all() and (z > 0).all()):
                raise ValueError("altitudes must be finite and > 0")
            object.__setattr__(self, "altitudes", np.broadcast_to(z, (len(p),)).copy())

    def __len__(self) -> int:
        return len(self.positions)

    def task_footprints(self, default_task: str) -> dict[str, Footprint]:
        """Task name → this group's footprint for it (a single footprint serves
        ``default_task``)."""
        if isinstance(self.footprints, Footprint):
            return {default_task: self.footprints}
        return dict(self.footprints)


@dataclass(frozen=True, eq=False)
class Event:
    """Something that happens at ``time``: agents lost, added, or given other tasks.

    ``lose``: agent indices; ``add``: a group that joins; ``reassign``: agent indices whose
    task map becomes ``tasks`` (task name → DF), with optional ``primary``.
    """

    time: float
    lose: Sequence[int] = ()
    add: AgentGroup | None = None
    reassign: Sequence[int] = ()
    tasks: Mapping[str, Footprint] | None = None
    primary: str | None = None


@dataclass(frozen=True)
class RandomLosses:
    """Each active agent is lost with rate ``rate`` per second (seeded, reproducible)."""

    rate: float
    seed: int = 0
    start: float = 0.0


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything a simulation needs. Build it in code or load it with ``load_scenario``."""

    grid: Grid
    agents: Sequence[AgentGroup]
    tasks: Sequence[Task]
    law: Law = field(default_factory=SwitchingLaw)
    dt: float = 0.05
    duration: float = 40.0
    stop_tolerance: float | None = None
    record_every: int = 1
    events: Sequence[Event] = ()
    random_losses: RandomLosses | None = None
    communication: Communication | None = None  # None: global knowledge
    name: str = "scenario"
    footprints: Mapping[str, Footprint] = field(default_factory=dict)
    source: str = ""
    notes: str = ""
    safety: Any = None  # a dfswarm.sim.safety.SafetyConfig: separation and keep-out zones
    # the mission's place on the Earth and its vehicle-plan settings, as plain data for the run's
    # files (dfswarm.mission.geo writes it, dfswarm.output.export reads it; never simulated)
    geo: Mapping[str, Any] | None = None
    # the [controller] gains: the law's own and any other law's the file gives (each law reads
    # those of its own law): what `dfswarm compare` gives each law it runs
    controller: Mapping[str, Any] = field(default_factory=dict)
    # the ground under an aerial mission (a dfswarm.sim.terrain.Terrain): the agents' altitudes
    # are heights above it; it changes no step, only what the recording and exports call altitude
    terrain: Any = None

    def __post_init__(self) -> None:
        from .laws import law_settings

        # the file's gains (other laws' too), and every gain the mission's law holds (the law
        # wins where they differ): what `compare` gives each law it runs, and what a dump writes
        gains = law_settings(self.law) if hasattr(self.law, "gains") else {}
        own = {k: v for k, v in gains.items() if v is not None}
        object.__setattr__(self, "controller", {**self.controller, **own})
        object.__setattr__(self, "agents", tuple(self.agents))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.time)))
        if not self.agents:
            raise ValueError("a scenario needs at least one agent group")
        if not self.tasks:
            raise ValueError("a scenario needs at least one task")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be > 0 (got {self.dt})")
        if not (math.isfinite(self.duration) and self.duration >= 0):
            raise ValueError(f"duration must be >= 0 (got {self.duration})")
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names must be distinct (got {names})")
        if self.terrain is not None:
            if self.terrain.grid != self.grid:
                raise ValueError("terrain: its grid is not the scenario's")
            if self.initial_altitudes is None:
                raise ValueError(
                    "terrain: only a mission whose agents have altitudes flies over it "
                    "(give [[agents]] altitudes)"
                )

    # ------------------------------------------------------------ agents
    @property
    def task_names(self) -> list[str]:
        """The tasks' names, in order."""
        return [t.name for t in self.tasks]

    @property
    def initial_positions(self) -> np.ndarray:
        """Positions of the agents present at t = 0, shape (N0, 2)."""
        return np.concatenate([g.positions for g in self.agents])

    @property
    def initial_headings(self) -> np.ndarray:
        """Every agent's initial heading, in file order, (N,)."""
        return np.concatenate([g.headings for g in self.agents])

    @property
    def initial_altitudes(self) -> np.ndarray | None:
        """Every agent's initial altitude (N,), or None when no group gives altitudes."""
        if not any(g.altitudes is not None for g in self.all_groups()):
            return None
        return np.concatenate([_altitudes(g) for g in self.agents])

    @property
    def n_agents(self) -> int:
        """The number of agents at the start."""
        return sum(len(g) for g in self.agents)

    def all_groups(self) -> list[AgentGroup]:
        """The initial groups, then the groups added by events (in time order)."""
        return list(self.agents) + [e.add for e in self.events if e.add is not None]

    def target_positions(self, t: float = 0.0) -> np.ndarray:
        """Every target's position at time ``t``, (m, 2), task by task."""
        from ..core.tasks import target_positions

        return np.concatenate([target_positions(k, t) for k in self.tasks]).reshape(-1, 2)

    def group_of(self) -> np.ndarray:
        """Index (into ``all_groups()``) of the group of every agent, in agent order."""
        return np.concatenate([np.full(len(g), i) for i, g in enumerate(self.all_groups())])

    def laws(self) -> list[Law]:
        """The law of each group (its own or the mission's), added groups included."""
        return [g.law or self.law for g in self.all_groups()]

    def slots_for(self, agent: int, group: AgentGroup, taskmap=None, primary=None) -> list[Slot]:
        """The (task, DF, weight) slots of one agent."""
        index = {t.name: k for k, t in enumerate(self.tasks)}
        return make_slots(self.tasks, index, agent, group, taskmap, primary)

    def _first_slots(self, n: int) -> tuple[Slot, ...]:
        """The slots of the first ``n`` agents, built once per ``n`` (the groups are frozen, so
        they cannot change): building 1,000 agents' slots costs more than their fields' pass."""
        cache = self._slot_cache
        if n not in cache:
            slots, a = [], 0
            for g in self.all_groups():
                for _ in range(len(g)):
                    if a < n:
                        slots += self.slots_for(a, g)
                    a += 1
            if n > a:
                raise ValueError(f"got {n} positions for {a} agents")
            cache.clear()  # one size at a time: the cache holds no more than the mission's slots
            cache[n] = tuple(slots)
        return cache[n]

    @cached_property
    def _slot_cache(self) -> dict[int, tuple[Slot, ...]]:
        return {}

    @cached_property
    def _law_cache(self) -> dict[str, list[Law]]:
        return {}

    # ------------------------------------------------------------ evaluation without a run
    @cached_property
    def engine(self) -> Engine:
        """A field engine on this scenario's grid and tasks."""
        from ..core.engine import Engine

        return Engine(self.grid, self.tasks)

    @cached_property
    def _scratch_engine(self) -> Engine:
        """An engine that reuses its arrays from call to call, every call from scratch (no
        incremental tiles): for :meth:`cost` and :meth:`control`, which return none of them.
        Fresh arrays cost page faults: 1 ms of a 13 ms command for 1,000 agents on 400²."""
        from ..core.engine import Engine

        eng = Engine(self.grid, self.tasks, reuse_buffers=True)
        eng.incremental = False
        return eng

    def _field(
        self, positions, headings=None, t: float = 0.0, altitudes=None, scratch: bool = False
    ) -> FieldState:
        """The fields at one configuration. ``scratch``: on the engine whose arrays the next
        call overwrites, for callers that return none of them (no fresh pages every call)."""
        pos = np.asarray(positions, float).reshape(-1, 2)
        groups = self.all_groups()
        slots = self._first_slots(len(pos))
        eng = self.engine
        if scratch:
            threads, eng = eng.threads, self._scratch_engine
            eng.threads = threads  # the scenario's engine's setting
        if altitudes is not None or self.initial_altitudes is not None:  # an aerial mission
            from .altitude import planar_slots

            z = np.concatenate([_altitudes(g) for g in groups]) if altitudes is None else \
                np.asarray(altitudes, float)  # fmt: skip
            eng.bind(planar_slots(list(slots), z, min(self.grid.dx, self.grid.dy)))
        elif eng.slots is not slots:  # bound already by the last call with as many agents
            eng.bind(slots)
        th = np.zeros(len(pos)) if headings is None else np.asarray(headings, float)
        return eng.evaluate(pos, th, t)

    def fields(self, positions, headings=None, t: float = 0.0, altitudes=None) -> FieldState:
        """Desired, current and error fields (per task) with agents at ``positions`` (and, in
        an aerial mission, ``altitudes``: default the groups' initial ones)."""
        return self._field(positions, headings, t, altitudes)

    def cost(self, positions, headings=None, t: float = 0.0, altitudes=None) -> float:
        """Mission cost J = Σ_k w_k J_k (Eq. 7) with the first len(positions) agents there
        (and, in an aerial mission, at ``altitudes``: default the groups' initial ones)."""
        return self._field(positions, headings, t, altitudes, scratch=True).cost

    def control(
        self, positions, law: str | Law | None = None, headings=None, t: float = 0.0
    ) -> np.ndarray:
        """Velocity command u (N, 2) of one law at one configuration, without simulating."""
        from .control import run_laws

        fs = self._field(positions, headings, t, scratch=True)
        n = len(fs.positions)
        group = self.group_of()[:n]
        laws = self._laws_for(law)
        members = [np.flatnonzero(group == gi) for gi in range(len(laws))]
        states = [lw.init(len(m)) for lw, m in zip(laws, members, strict=True)]
        return run_laws(laws, states, fs, members)[0]

    def _laws_for(self, law: str | Law | None) -> list[Law]:
        """Each group's law for :meth:`control`; a law given by name is built once per name
        (the groups and their laws are frozen; building one costs 0.4 ms)."""
        if not isinstance(law, str):
            return [resolve_law(law, lw) for lw in self.laws()]
        cache = self._law_cache
        if law not in cache:
            cache[law] = [resolve_law(law, lw) for lw in self.laws()]
        return list(cache[law])

    def local(self, positions, radius: float = 0.0, headings=None) -> Local:
        """The local integrals (gradient, C_i^R within ``radius``, ∫ D_i) of every agent at
        ``positions``."""
        fs = self._field(positions, headings)
        return fs.local(np.arange(len(fs.positions)), radius)


def _altitudes(group: AgentGroup) -> np.ndarray:
    """A group's altitudes (NaN for a planar group in a mission with altitudes)."""
    return group.altitudes if group.altitudes is not None else np.full(len(group), np.nan)


def make_slots(tasks, index, agent: int, group: AgentGroup, taskmap, primary) -> list[Slot]:
    """The (task, DF, command weight ω) slots of one agent: by default ω_k = w_k; ``primary``
    keeps only that task's weight; the group's ``weights`` set ω explicitly."""
    taskmap = group.task_footprints(tasks[0].name) if taskmap is None else taskmap
    primary = group.primary if primary is None else primary
    slots = []
    for name, fp in taskmap.items():
        k = index[name]
        w = tasks[k].weight
        if group.weights is not None:
            w = float(group.weights.get(name, 0.0))
        elif primary is not None:
            w = tasks[k].weight if name == primary else 0.0
        slots.append(Slot(agent, k, fp, w))
    return slots


def resolve_law(law: str | Law | None, group_law: Law) -> Law:
    """The law to use for a group: its own, another object, or a named law with its gains."""
    if law is None:
        return group_law
    if isinstance(law, str):
        return make_law(law, **law_settings(group_law))
    return law
