"""The one time loop: :class:`Simulator`, stepped by ``simulate()``, the live server, the
learning environments and any outside loop (a robot, a ROS node).

One step, in one place, in this order::

    bind (who serves which task) → fields (D*, D, E, J) → what each agent knows → laws
    → outside commands → safety filter → vehicle dynamics → time advances → events due
    → communication round (what each agent hears, for the next step)

``reset()`` gives the state at t = 0 (events due at 0 applied); ``step(state, command)`` gives
the next state and an :class:`Evaluation` of the instant it started from (cost, modes and
commands at that time). ``evaluate(state)`` gives that evaluation without stepping; it is
cached, so evaluating and then stepping the same state computes the fields once. Mission edits
(:mod:`dfswarm.sim.edits`) take effect at the next evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .commands import CommandError as CommandError  # re-exported
from .commands import parse_command
from .context import Context, Probe, SafetyFilterLike
from .control import run_laws
from .dynamics import Vehicle, group_vehicle
from .edits import MissionEdits
from .information import Communication, Knowledge, knowledge_model
from .state import Mode, SimState, Status

if TYPE_CHECKING:
    from ..core.engine import FieldState
    from .laws import Law
    from .scenario import AgentGroup, Scenario

MAX_STEPS = 10_000_000  # past this the record alone would not fit in memory


MAX_STEP_IN_DIAGONALS = 1000.0  # a commanded step longer than this many diagonals: an error


class SimulationError(RuntimeError):
    """A run that went wrong: a non-finite cost, command or position."""

    def __init__(self, step: int, time: float, quantity: str, detail: str = "") -> None:
        self.step, self.time, self.quantity = step, time, quantity
        hint = "gains or DF amplitudes are probably too large for this time step"
        what = "is too large" if quantity == "a step length" else "is not finite"
        msg = f"step {step} (t = {time:.6g} s): {quantity} {what}"
        super().__init__(f"{msg}{' ' + detail if detail else ''} ({hint})")


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The fields of one state and what every law asks of its agents at that instant.

    ``fields`` is overwritten by the simulator's next evaluation (its arrays are reused).
    """

    time: float
    fields: FieldState
    cost: float
    task_cost: np.ndarray  # (M,)
    command: np.ndarray  # (n, 2) the laws' velocity commands
    turn: np.ndarray  # (n,) heading rates
    mode: np.ndarray  # (n,) int8 Mode
    membership: np.ndarray  # (n, M) bool: active agent serves task
    law_states: tuple[Any, ...]
    members: list[np.ndarray] = field(default_factory=list)  # per group: its active agents
    informed: Any = None  # what the laws read when agents act on their own estimates
    climb: np.ndarray | None = None  # (n,) the laws' climb rates (altitude missions)
    descent_z: np.ndarray | None = None  # (n,) −∂J/∂z_i (altitude missions)


@dataclass(frozen=True, eq=False)
class StepInfo:
    """What one :meth:`Simulator.step` did: the evaluation it started from and the velocity
    commands it applied (after outside commands and the safety filter)."""

    evaluation: Evaluation
    command: np.ndarray  # (n, 2) applied
    mode: np.ndarray  # (n,) int8: EXTERNAL where an outside command replaced the law's
    extra: Mapping[str, Any]

    @property
    def cost(self) -> float:
        """The mission cost J at this step."""
        return self.evaluation.cost


# Plug-in hooks get a narrow context (:mod:`.context`), the state and what they act on.
SafetyFilter = SafetyFilterLike


class Simulator(MissionEdits):
    """A mission, stepped one instant at a time.

    ``law`` overrides every group's law (a name keeps the group's gains); ``backend`` and
    ``pf_method`` choose the numerical path (see :class:`dfswarm.core.engine.Engine`);
    ``dt`` and ``duration`` override the scenario's; ``communication`` (a
    :class:`dfswarm.Communication`) overrides the scenario's information model; ``threads``:
    how many cores the kernels use (None: all; the results do not depend on it).
    """

    def __init__(
        self,
        scenario: Scenario,
        law: str | Law | None = None,
        *,
        backend: str = "fast",
        pf_method: str = "auto",
        dt: float | None = None,
        duration: float | None = None,
        safety: SafetyFilter | None = None,
        communication: Communication | None = None,
        threads: int | None = None,
    ) -> None:
        from ..core.engine import Engine
        from .scenario import resolve_law

        sc = scenario
        self.scenario = sc
        self.dt = sc.dt if dt is None else float(dt)
        self.duration = sc.duration if duration is None else float(duration)
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"dt must be > 0 (got {self.dt})")
        if not (self.duration >= 0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be finite and >= 0 (got {self.duration})")
        if self.duration / self.dt > MAX_STEPS:
            raise ValueError(
                f"the run would take {self.duration / self.dt:.3g} steps (at most {MAX_STEPS:,})"
            )
        self.steps = int(round(self.duration / self.dt))
        self.grid = sc.grid
        self.tasks = list(sc.tasks)
        self.groups: list[AgentGroup] = sc.all_groups()
        self.laws: list[Law] = [resolve_law(law, lw) for lw in sc.laws()]
        self.vehicles: list[Vehicle] = [group_vehicle(g) for g in self.groups]
        self.events = list(sc.events)
        # what each agent knows (None or "global": the error field itself)
        self.communication = (
            getattr(sc, "communication", None) if communication is None else communication
        )
        self.knowledge: Knowledge = knowledge_model(self.communication)
        self._check_plugins()
        # plug-ins: per-sample quantities the Recorder keeps (name -> f(context, state, ev) ->
        # array with one row per agent, or a number); they land in Result.extra[name]
        self.probes: dict[str, Probe] = {}
        if safety is None and getattr(sc, "safety", None) is not None:
            from .safety import make_filter

            safety = make_filter(sc.safety)  # the scenario's [safety] / [[obstacles]]
        self.safety = safety
        self.probes.update(getattr(safety, "probes", None) or {})
        self.probes.update(self.knowledge.probes)
        self.engine = Engine(sc.grid, self.tasks, backend=backend, pf_method=pf_method,
                             reuse_buffers=True, threads=threads)  # fmt: skip
        self.pf_counts: dict[str, int] = {}
        self.version = 0  # bumped by every mission edit
        self._bound: tuple | None = None
        self._serving = np.zeros((0, len(self.tasks)), dtype=bool)
        self._cache: tuple[SimState, int, Evaluation] | None = None
        self._members: tuple | None = None  # (status, group, (groups, version), members)
        (x0, x1), (y0, y1) = sc.grid.bounds  # a speed bound far inside the step-length check's
        self._quick_step_bound = (
            math.sqrt(2.0) * self.dt / (0.5 * MAX_STEP_IN_DIAGONALS * math.hypot(x1 - x0, y1 - y0))
        )
        self._slots: list = []
        self._init_aerial()
        self._init_target_ids()

    def _init_aerial(self) -> None:
        """Altitude missions: each group's vertical limits and altitude-descent gain."""
        from .altitude import AltitudeLimits, altitude_gain

        self.aerial = self.scenario.initial_altitudes is not None
        self.altitude_limits = [g.altitude_limits or AltitudeLimits() for g in self.groups]
        self.altitude_gains = [altitude_gain(g, lw) for g, lw in
                               zip(self.groups, self.laws, strict=True)]  # fmt: skip
        if not self.aerial:
            return
        if self.communication is not None:
            raise ValueError("altitudes: agents that choose their altitude need global "
                             "knowledge (no [communication] yet)")  # fmt: skip
        for i, (g, lim) in enumerate(zip(self.groups, self.altitude_limits, strict=True)):
            if g.altitudes is None or lim.min_altitude > 0:
                continue
            if any(hasattr(fp, "at") for fp in g.task_footprints(self.tasks[0].name).values()):
                raise ValueError(f"group {g.name or i}: an altitude-dependent DF needs "
                                 "min_altitude > 0")  # fmt: skip

    @property
    def context(self) -> Context:
        """What the plug-ins (safety filter, probes) read: grid, dt, vehicles."""
        return Context(self.grid, self.dt, tuple(self.vehicles))

    def _check_plugins(self) -> None:
        """Refuse (one-line ValueError) laws or footprints the knowledge model cannot serve."""
        fps = [fp for g in self.groups for fp in g.task_footprints(self.tasks[0].name).values()]
        self.knowledge.check(self.laws, fps)

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> SimState:
        """The state at t = 0: the initial agents active, event-added ones pending, the
        events due at t = 0 applied. ``seed`` overrides the random losses' seed."""
        sc = self.scenario
        group = np.concatenate([np.full(len(g), i) for i, g in enumerate(self.groups)])
        n, n0 = len(group), sc.n_agents
        pos = np.full((n, 2), np.nan)
        th = np.zeros(n)
        status = np.full(n, Status.PENDING, dtype=np.int8)
        pos[:n0], th[:n0], status[:n0] = sc.initial_positions, sc.initial_headings, Status.ACTIVE
        task0 = self.tasks[0].name
        rng_state = None
        if sc.random_losses is not None:
            s = sc.random_losses.seed if seed is None else seed
            rng_state = np.random.default_rng(s).bit_generator.state
        state = SimState(
            step=0,
            time=0.0,
            positions=pos,
            headings=th,
            velocities=np.zeros((n, 2)),
            status=status,
            group=group,
            taskmaps=tuple(self.groups[g].task_footprints(task0) for g in group),
            primary=tuple(self.groups[g].primary for g in group),
            law_states=tuple(lw.init(len(g)) for lw, g in zip(self.laws, self.groups, strict=True)),
            rng_state=rng_state,
        )
        if self.aerial:
            z = np.full(n, np.nan)
            z[:n0] = sc.initial_altitudes
            state = state.replace(altitudes=z)
        return self._communicate(self._apply_due(state, random=False), None)

    # ------------------------------------------------------------------ evaluate
    def evaluate(self, state: SimState) -> Evaluation:
        """Fields, costs and the laws' commands at ``state`` (cached for the last state)."""
        c = self._cache
        if c is not None and c[0] is state and c[1] == self.version:
            return c[2]
        self._bind(state)
        pos = np.where(np.isnan(state.positions), 0.0, state.positions)
        fs = self.engine.evaluate(pos, state.headings, state.time)
        members = self.members(state)
        view = self.knowledge.fields(fs, state)
        u, turn, mode, law_states, methods = run_laws(
            self.laws, self.law_states_for(state), view, members
        )
        for m in methods:
            self.pf_counts[m] = self.pf_counts.get(m, 0) + 1
        climb = descent = None
        if state.altitudes is not None:
            from .altitude import altitude_descent, climb_rates

            descent = altitude_descent(fs, self._slots, state.altitudes)
            climb = climb_rates(descent, mode, members, self.altitude_gains)
        ev = Evaluation(
            time=state.time,
            fields=fs,
            cost=fs.cost,
            task_cost=fs.task_cost,
            command=u,
            turn=turn,
            mode=mode,
            membership=self._serving & state.active[:, None],
            law_states=law_states,
            informed=None if view is fs else view,
            members=members,
            climb=climb,
            descent_z=descent,
        )
        if not math.isfinite(fs.cost):
            raise SimulationError(state.step, state.time, "the cost J")
        self._cache = (state, self.version, ev)
        return ev

    def members(self, state: SimState) -> list[np.ndarray]:
        """Per group: its active agents (global indices, ascending). Kept while the state's
        status and group arrays (read-only, so the same object holds the same values) are
        those of the last call."""
        m = self._members
        if m is not None and m[0] is state.status and m[1] is state.group and \
                m[2] == (len(self.groups), self.version):  # fmt: skip
            return list(m[3])
        act = np.flatnonzero(state.active)
        g = state.group[act]
        out = [act[g == gi] for gi in range(len(self.groups))]
        for a in out:
            a.flags.writeable = False  # shared by the calls that find them here
        self._members = (state.status, state.group, (len(self.groups), self.version), out)
        return list(out)

    def _bind_slots(self, slots: list, state: SimState) -> None:
        """Bind ``slots``; with altitudes, each DF taken at its agent's altitude."""
        if state.altitudes is None:
            self.engine.bind(slots)
            return
        from .altitude import planar_slots

        h = min(self.grid.dx, self.grid.dy)
        # every agent's DF is its own: its disks bound as one row group (one kernel call)
        self.engine.bind(planar_slots(slots, state.altitudes, h), per_agent=True)

    def _bind(self, state: SimState) -> None:
        """Tell the engine who serves which task with which DF (only when that changed)."""
        key = (state.status.tobytes(), id(state.taskmaps), id(state.primary), self.version,
               None if state.altitudes is None else state.altitudes.tobytes())  # fmt: skip
        if self._bound is not None and self._bound[0] == key and self._bound[1] is state.taskmaps:
            return
        b = self._bound
        if (
            state.altitudes is not None
            and b is not None
            and b[0][:4] == key[:4]
            and b[1] is state.taskmaps
        ):  # only the altitudes changed: the same slots, new members
            self._bind_slots(self._slots, state)
            self._bound = (key, state.taskmaps)
            return
        sc = self.scenario
        scn = _ScenarioView(sc, self.tasks)
        slots = []
        for a in np.flatnonzero(state.active):
            grp = self.groups[state.group[a]]
            slots += scn.slots_for(int(a), grp, state.taskmaps[a], state.primary[a])
        self._slots = slots
        self._bind_slots(slots, state)
        serving = np.zeros((state.n_agents, len(self.tasks)), dtype=bool)
        for s in slots:
            serving[s.agent, s.task] = True
        self._serving = serving
        self._bound = (key, state.taskmaps)

    # ------------------------------------------------------------------ step
    def _check_step_length(self, state: SimState, agents, u: np.ndarray, vehicle) -> None:
        """A step far longer than the whole domain (MAX_STEP_IN_DIAGONALS times its diagonal)
        means gains far too large for ``dt``: the agent would only be thrown against the
        border, and the run would look fine. Stop instead."""
        # |u| ≤ √2·max(|u_x|, |u_y|): far below the limit (every sane step), nothing to check
        if len(u) == 0 or float(np.abs(u).max()) * self._quick_step_bound < 1.0:
            return
        speed = np.hypot(u[:, 0], u[:, 1])
        cap = getattr(vehicle, "max_speed", None)
        if cap is not None:
            speed = np.minimum(speed, cap)
        (x0, x1), (y0, y1) = self.grid.bounds
        diagonal = math.hypot(x1 - x0, y1 - y0)
        k = int(np.argmax(speed))
        if speed[k] * self.dt > MAX_STEP_IN_DIAGONALS * diagonal:
            raise SimulationError(
                state.step,
                state.time,
                "a step length",
                f"(agent {int(agents[k])} would move {speed[k] * self.dt:.3g} in one step, over "
                f"{MAX_STEP_IN_DIAGONALS:g} times the domain's diagonal {diagonal:.3g})",
            )

    def step(
        self, state: SimState, command: Mapping[int, Any] | np.ndarray | None = None
    ) -> tuple[SimState, StepInfo]:
        """Advance one step of ``dt``. ``command`` replaces the laws' velocity command for the
        agents it names: a mapping {agent: (vx, vy)}, or an (n, 2) array whose NaN rows
        leave those agents to their law. In an altitude mission a command may also carry a
        climb rate, (vx, vy, vz) or an (n, 3) array; without one a commanded agent holds its
        altitude. The vertical limits clip vz as they clip the laws' climb rates."""
        ev = self.evaluate(state)
        u = ev.command.copy()
        mode = ev.mode.copy()
        idx, vz = np.zeros(0, dtype=np.int64), None
        if command is not None:
            idx, cmd, vz = parse_command(state, command)
            u[idx] = cmd
            mode[idx] = Mode.EXTERNAL
        climb = None
        if state.altitudes is not None and ev.climb is not None:
            climb = np.where(mode == Mode.EXTERNAL, 0.0, ev.climb)
            if vz is not None:  # outside climb rates (vx, vy, vz commands)
                climb[idx] = vz
        if self.safety is not None:
            if climb is not None and getattr(self.safety, "vertical", False):
                from .altitude import climb_bounds
                from .safety_vertical import filter_3d

                bounds = climb_bounds(self.groups, self.altitude_limits, state, ev.members, self.dt)
                u, climb = filter_3d(self.safety, self.context, state, u, climb, bounds)
            else:
                u = self.safety(self.context, state, u)
        act = state.active
        every = bool(act.all())  # then no agent need be picked out (the common case)
        if not np.isfinite(u if every else u[act]).all():
            bad = int(np.flatnonzero(act & ~np.isfinite(u).all(axis=1))[0])
            raise SimulationError(state.step, state.time, "the velocity command", f"(agent {bad})")
        pos = np.array(state.positions)
        th = np.array(state.headings)
        vel = np.array(state.velocities)
        if not every:
            vel[~act] = 0.0
        for gi, ag in enumerate(ev.members):
            if ag.size:
                self._check_step_length(state, ag, u[ag], self.vehicles[gi])
                pos[ag], th[ag], vel[ag] = self.vehicles[gi].move(
                    self.grid, pos[ag], th[ag], vel[ag], u[ag], ev.turn[ag], self.dt
                )
        if not np.isfinite(pos if every else pos[act]).all():
            raise SimulationError(state.step, state.time, "a position")
        k = state.step + 1
        changes: dict[str, Any] = {}
        if state.altitudes is not None and climb is not None:
            z = np.array(state.altitudes)
            for gi, ag in enumerate(ev.members):
                if ag.size and self.groups[gi].altitudes is not None:
                    z[ag], _ = self.altitude_limits[gi].step(z[ag], climb[ag], self.dt)
            changes["altitudes"] = z
        nxt = state.replace(
            step=k,
            time=k * self.dt,
            positions=pos,
            headings=th,
            velocities=vel,
            law_states=ev.law_states,
            **changes,
        )
        return self._communicate(self._apply_due(nxt), state), StepInfo(ev, u, mode, {})

    def _communicate(self, state: SimState, before: SimState | None) -> SimState:
        """One communication round on the new poses (nothing with global knowledge)."""
        return self.knowledge.round(state, before)

    def finished(self, state: SimState) -> bool:
        """True once the run's duration is reached."""
        return state.step >= self.steps

    def converged(self, state: SimState) -> bool:
        """True when the scenario's stop tolerance is met at ``state``."""
        tol = self.scenario.stop_tolerance
        return tol is not None and self.evaluate(state).cost <= tol

    # ------------------------------------------------------------------ events
    def _apply_due(self, state: SimState, random: bool = True) -> SimState:
        """Apply the scheduled events due at ``state.time`` (an event at τ acts on the first
        step at or after τ), then the random losses of this step."""
        t, k = state.time, state.next_event
        status, pos, th = state.status, state.positions, state.headings
        taskmaps, primary, alt = state.taskmaps, state.primary, state.altitudes
        changed = False
        while k < len(self.events) and self.events[k].time <= t + 1e-9 * self.dt:
            ev = self.events[k]
            k += 1
            if not changed:
                status, pos, th = status.copy(), pos.copy(), th.copy()
                changed = True
            for a in ev.lose:
                if status[a] == Status.ACTIVE:
                    status[a] = Status.LOST
            if ev.add is not None:
                a0 = self._added_start(ev.add)
                sl = slice(a0, a0 + len(ev.add))
                pos[sl], th[sl], status[sl] = ev.add.positions, ev.add.headings, Status.ACTIVE
                if alt is not None and ev.add.altitudes is not None:
                    alt = alt.copy()
                    alt[sl] = ev.add.altitudes
            if ev.reassign:
                tm, pr = list(taskmaps), list(primary)
                for a in ev.reassign:
                    tm[a], pr[a] = dict(ev.tasks or {}), ev.primary
                taskmaps, primary = tuple(tm), tuple(pr)
        rng_state = state.rng_state
        losses = self.scenario.random_losses
        if random and losses is not None and rng_state is not None and t >= losses.start:
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = rng_state
            p_loss = -math.expm1(-losses.rate * self.dt)
            hit = (status == Status.ACTIVE) & (rng.random(len(status)) < p_loss)
            rng_state = rng.bit_generator.state
            if hit.any():
                if not changed:
                    status = status.copy()
                status[hit] = Status.LOST
        if k == state.next_event and rng_state is state.rng_state:
            return state
        return state.replace(status=status, positions=pos, headings=th, taskmaps=taskmaps,
                             primary=primary, next_event=k, rng_state=rng_state,
                             altitudes=alt)  # fmt: skip

    def _added_start(self, group: AgentGroup) -> int:
        """Index of the first agent of an event-added group."""
        a = 0
        for g in self.groups:
            if g is group:
                return a
            a += len(g)
        raise KeyError("group not in this simulator")


class _ScenarioView:
    """The scenario's slot rule (task weights, primary, per-group weights) over the
    simulator's current tasks (which edits may have replaced)."""

    def __init__(self, scenario: Scenario, tasks) -> None:
        self._index = {t.name: k for k, t in enumerate(tasks)}
        self._tasks = tasks

    def slots_for(self, agent, group, taskmap, primary):
        from .scenario import make_slots

        return make_slots(self._tasks, self._index, agent, group, taskmap, primary)
