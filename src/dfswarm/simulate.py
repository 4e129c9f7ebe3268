"""The time loop (Eq. 1, single integrator, fixed step) and its :class:`Result`."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .engine import Engine, Slot
from .laws import INACTIVE, Law
from .scenario import Scenario, _resolve_law

PENDING, ACTIVE, LOST = 0, 1, 2
MAX_STEPS = 10_000_000  # past this the record alone would not fit in memory
STATUS_NAMES = {PENDING: "pending", ACTIVE: "active", LOST: "lost"}


@dataclass(eq=False)
class Result:
    """A simulation's record, as plain NumPy arrays (T samples, N agents, M tasks)."""

    scenario: Scenario
    law: str
    time: np.ndarray  # (T,) s
    positions: np.ndarray  # (T, N, 2); NaN before an agent joins, last position once lost
    headings: np.ndarray  # (T, N) rad
    cost: np.ndarray  # (T,) mission cost J = Σ w_k J_k
    task_cost: np.ndarray  # (T, M)
    mode: np.ndarray  # (T, N) int8: 0 gradient, 1 potential, −1 not active
    status: np.ndarray  # (T, N) int8: 0 pending, 1 active, 2 lost
    membership: np.ndarray  # (T, N, M) bool: agent serves task at that time
    target_positions: np.ndarray  # (T, W, 2) every target of every task; NaN when absent
    target_task: np.ndarray  # (W,) task index of each target
    final_desired: list[np.ndarray] = field(default_factory=list)  # per task (nx, ny)
    final_error: list[np.ndarray] = field(default_factory=list)
    wall_time_s: float = 0.0
    stopped_early: bool = False
    laws: list[Law] = field(default_factory=list)  # the law each group ran (all_groups order)
    dt: float = 0.0  # the step and duration that actually ran (they may override the scenario's)
    duration: float = 0.0
    record_every: int = 1
    pf_methods: dict[str, int] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Integration steps that ran (samples are recorded every ``record_every`` steps)."""
        return int(round(self.time[-1] / self.dt)) if self.dt > 0 else len(self.time) - 1

    @property
    def task_names(self) -> list[str]:
        return self.scenario.task_names

    @property
    def final_status(self) -> list[str]:
        return [STATUS_NAMES[int(s)] for s in self.status[-1]]

    def final_positions(self) -> np.ndarray:
        """Each agent's last known position (a lost agent keeps where it was lost)."""
        return last_valid(self.positions)

    def gains(self) -> list[dict[str, Any]]:
        """Per group: its name, size, the law it ran and that law's gains."""
        groups = self.scenario.all_groups()
        laws = self.laws or [g.law or self.scenario.law for g in groups]
        return [
            {"group": g.name or f"group {i}", "n_agents": len(g), "law": lw.name,
             "gains": {k: float(v) for k, v in lw.gains().items() if v is not None}}
            for i, (g, lw) in enumerate(zip(groups, laws, strict=True))
        ]  # fmt: skip

    def summary(self) -> dict[str, Any]:
        from .io import summary

        return summary(self)

    def save(self, directory: str | Path, *, figure: bool = True) -> Path:
        """Write summary.json, trajectory.nc and (by default) figure.png, atomically."""
        from .io import save_result

        return save_result(self, directory, figure=figure)

    def plot(self, ax=None, **kwargs):
        """Trajectories over footprints (and the cost) — see :func:`dfswarm.plot.plot_result`."""
        from .plot import plot_result

        return plot_result(self, ax=ax, **kwargs)


def last_valid(positions: np.ndarray) -> np.ndarray:
    """For (T, N, 2) tracks, the last non-NaN position of each agent (NaN if never placed)."""
    ok = ~np.isnan(positions[..., 0])
    T = positions.shape[0]
    last = T - 1 - np.argmax(ok[::-1], axis=0)
    out = positions[last, np.arange(positions.shape[1])].copy()
    out[~ok.any(axis=0)] = np.nan
    return out


def simulate(
    scenario: Scenario,
    law: str | Law | None = None,
    *,
    backend: str = "fast",
    pf_method: str = "auto",
    duration: float | None = None,
    dt: float | None = None,
    record_every: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Run a scenario and return its :class:`Result`.

    ``law`` overrides every group's law (a name keeps the group's gains); ``backend`` and
    ``pf_method`` choose the numerical path (see :class:`dfswarm.engine.Engine`);
    ``progress(step, steps)`` is called after every step. Deterministic for a given scenario.
    """
    t_start = _time.perf_counter()
    sc = scenario
    dt = sc.dt if dt is None else float(dt)
    duration = sc.duration if duration is None else float(duration)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be > 0 (got {dt})")
    record_every = sc.record_every if record_every is None else int(record_every)
    if record_every < 1:
        raise ValueError("record_every must be >= 1")
    if not (duration >= 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be finite and >= 0 (got {duration})")
    if duration / dt > MAX_STEPS:
        raise ValueError(f"the run would take {duration / dt:.3g} steps (at most {MAX_STEPS:,})")
    steps = int(round(duration / dt))

    groups = sc.all_groups()
    group_of = sc.group_of()
    n = len(group_of)
    laws = [_resolve_law(law, lw) for lw in sc.laws()]
    law_names = sorted({lw.name for lw in laws})
    speed = np.array([g.max_speed or np.inf for g in groups])[group_of]

    pos = np.full((n, 2), np.nan)
    th = np.zeros(n)
    status = np.full(n, PENDING, dtype=np.int8)
    n0 = sc.n_agents
    pos[:n0] = sc.initial_positions
    th[:n0] = sc.initial_headings
    status[:n0] = ACTIVE
    taskmap: list[dict | None] = [None] * n
    primary: list[str | None] = [g.primary for g in groups for _ in range(len(g))]
    for a in range(n):
        taskmap[a] = groups[group_of[a]].task_footprints(sc.tasks[0].name)
    starts = np.cumsum([0] + [len(g) for g in groups])
    added = {id(g): starts[i] for i, g in enumerate(groups)}

    engine = Engine(sc.grid, sc.tasks, backend=backend, pf_method=pf_method, reuse_buffers=True)
    states = [lw.init(int(np.sum(group_of == gi))) for gi, lw in enumerate(laws)]
    members = [np.flatnonzero(group_of == gi) for gi in range(len(groups))]
    rng = np.random.default_rng(sc.random_losses.seed) if sc.random_losses else None

    M = len(sc.tasks)
    targets = [(k, tg) for k, task in enumerate(sc.tasks) for tg in task.targets]
    n_rec = steps // record_every + 2
    rec = {
        "time": np.zeros(n_rec),
        "positions": np.full((n_rec, n, 2), np.nan),
        "headings": np.zeros((n_rec, n)),
        "cost": np.zeros(n_rec),
        "task_cost": np.zeros((n_rec, M)),
        "mode": np.full((n_rec, n), INACTIVE, dtype=np.int8),
        "status": np.zeros((n_rec, n), dtype=np.int8),
        "membership": np.zeros((n_rec, n, M), dtype=bool),
        "targets": np.full((n_rec, len(targets), 2), np.nan),
    }
    pending_events = list(sc.events)
    pf_counts: dict[str, int] = {}
    rebind = True
    r = 0
    mode = np.full(n, INACTIVE, dtype=np.int8)
    stopped_early = False
    k = 0
    while True:
        t = k * dt
        # events due by now (an event at time τ acts on the first step at or after τ)
        while pending_events and pending_events[0].time <= t + 1e-9 * dt:
            ev = pending_events.pop(0)
            for a in ev.lose:
                if status[a] == ACTIVE:
                    status[a] = LOST
            if ev.add is not None:
                a0 = added[id(ev.add)]
                sl = slice(a0, a0 + len(ev.add))
                pos[sl], th[sl], status[sl] = ev.add.positions, ev.add.headings, ACTIVE
            for a in ev.reassign:
                taskmap[a] = dict(ev.tasks or {})
                primary[a] = ev.primary
            rebind = True
        if rng is not None and k > 0 and t >= sc.random_losses.start:
            p_loss = -math.expm1(-sc.random_losses.rate * dt)
            hit = (status == ACTIVE) & (rng.random(n) < p_loss)
            if hit.any():
                status[hit] = LOST
                rebind = True
        active = status == ACTIVE
        if rebind:
            slots: list[Slot] = []
            for a in np.flatnonzero(active):
                slots += sc.slots_for(int(a), groups[group_of[a]], taskmap[a], primary[a])
            engine.bind(slots)
            serving = np.zeros((n, M), dtype=bool)
            for s in slots:
                serving[s.agent, s.task] = True
            rebind = False
        fs = engine.evaluate(np.where(np.isnan(pos), 0.0, pos), th, t)

        u = np.zeros((n, 2))
        turn = np.zeros(n)
        mode[:] = INACTIVE
        for gi, lw in enumerate(laws):
            ag = members[gi][active[members[gi]]]
            if ag.size == 0:
                continue
            ug, wg, st = lw.step(states[gi], fs, ag)
            u[ag], turn[ag], mode[ag] = ug, wg, st.mode
            if engine.last_pf_method:
                pf_counts[engine.last_pf_method] = pf_counts.get(engine.last_pf_method, 0) + 1
                engine.last_pf_method = ""

        done = k >= steps or (sc.stop_tolerance is not None and fs.cost <= sc.stop_tolerance)
        if k % record_every == 0 or done:
            rec["time"][r] = t
            rec["positions"][r] = np.where(status[:, None] == PENDING, np.nan, pos)
            rec["headings"][r] = th
            rec["cost"][r] = fs.cost
            rec["task_cost"][r] = fs.task_cost
            rec["mode"][r] = mode
            rec["status"][r] = status
            rec["membership"][r] = serving & active[:, None]
            for w, (_, tg) in enumerate(targets):
                if tg.schedule.active(t):
                    rec["targets"][r, w] = tg.position_at(t)
            r += 1
        if done:
            stopped_early = k < steps
            break
        # Eq. 1 with an optional speed limit; Q is closed: a step leaving it ends on its edge
        norm = np.hypot(u[:, 0], u[:, 1])
        scale = np.where(norm > speed, speed / np.where(norm > 0, norm, 1.0), 1.0)
        moving = active
        pos[moving] = sc.grid.clip(pos[moving] + dt * u[moving] * scale[moving, None])
        th[moving] += dt * turn[moving]
        k += 1
        if progress is not None:
            progress(k, steps)

    return Result(
        scenario=sc,
        law="+".join(law_names),
        time=rec["time"][:r],
        positions=rec["positions"][:r],
        headings=rec["headings"][:r],
        cost=rec["cost"][:r],
        task_cost=rec["task_cost"][:r],
        mode=rec["mode"][:r],
        status=rec["status"][:r],
        membership=rec["membership"][:r],
        target_positions=rec["targets"][:r],
        target_task=np.array([k_ for k_, _ in targets], dtype=np.int64),
        final_desired=[d.copy() for d in fs.desired],
        final_error=[e.copy() for e in fs.error],
        wall_time_s=_time.perf_counter() - t_start,
        stopped_early=stopped_early,
        laws=laws,
        dt=dt,
        duration=duration,
        record_every=record_every,
        pf_methods=pf_counts,
    )
