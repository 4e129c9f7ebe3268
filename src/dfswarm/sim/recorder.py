"""What a run keeps: :class:`Recorder` samples states and their evaluations every
``every`` steps (and the last one) and turns them into a :class:`Result`.

Agents and targets may be added while running: each sample holds what existed then, and the
result pads what did not exist yet (NaN positions, pending status, inactive mode).
"""

from __future__ import annotations

import time as _time
from typing import TYPE_CHECKING, Any

import numpy as np

from .result import Result
from .state import PENDING, Mode, SimState, Status

if TYPE_CHECKING:
    from .simulator import Evaluation, Simulator


class Recorder:
    """Samples of a run. ``record(sim, state, ev)`` keeps one sample when ``state.step`` is a
    multiple of ``every`` or ``force`` is set."""

    def __init__(self, every: int = 1) -> None:
        if int(every) < 1:
            raise ValueError("record_every must be >= 1")
        self.every = int(every)
        self.samples: list[dict[str, Any]] = []
        self.started = _time.perf_counter()
        self.last: Evaluation | None = None
        # the targets of the last sample, kept while they cannot change: the same tasks (by
        # identity), none moving, none appearing or vanishing (one dict shared by the samples)
        self._fixed: tuple[Any, ...] | None = None

    def _targets(self, sim: Simulator, t: float) -> dict[int, tuple[int, np.ndarray]]:
        """{target id: (task index, position)} of the targets present at ``t``."""
        fixed = self._fixed
        if (fixed is not None and fixed[0] is sim and fixed[1] == sim.version
                and len(fixed[2]) == len(sim.tasks)
                and all(a is b for a, b in zip(fixed[2], sim.tasks, strict=True))):  # fmt: skip
            return fixed[3]
        every = sim.targets()
        targets = {i: (k, tg.position_at(t)) for i, k, tg in every if tg.schedule.active(t)}
        still = all(not tg.moving and not tg.schedule.changes for _, _, tg in every)
        self._fixed = (sim, sim.version, tuple(sim.tasks), targets) if still else None
        return targets

    def due(self, state: SimState) -> bool:
        """Whether ``state``'s step is one to record (every ``every``-th)."""
        return state.step % self.every == 0

    def record(self, sim: Simulator, state: SimState, ev: Evaluation, force: bool = False) -> None:
        """Keep a sample of ``state`` and its evaluation ``ev`` if due (or if ``force``)."""
        if not (force or self.due(state)):
            return
        t = state.time
        targets = self._targets(sim, t)
        # no agent pending when all are active (the common case): a plain copy
        if state.active.all():
            positions = np.array(state.positions)
        else:
            positions = np.where(state.status[:, None] == PENDING, np.nan, state.positions)
        self.samples.append(
            {
                "time": t,
                "positions": positions,
                "headings": np.array(state.headings),
                "cost": ev.cost,
                "task_cost": np.array(ev.task_cost),
                "mode": np.array(ev.mode),
                "status": np.array(state.status),
                "membership": np.array(ev.membership),
                "targets": targets,
                # the probes read the context (grid, dt, vehicles), not the simulator
                "extra": _probe(sim, state, ev) if sim.probes else {},
                "altitudes": None if state.altitudes is None else np.array(state.altitudes),
            }
        )
        self.last = ev

    def result(
        self, sim: Simulator, *, stopped_early: bool = False, handover: bool = False
    ) -> Result:
        """The samples as a :class:`Result` (padded to the largest swarm and target set).

        ``handover``: nothing steps ``sim`` again (:func:`simulate` built it for this run),
        so the last fields' arrays go into the Result as they are instead of copies (two
        grid-sized copies per task: 5 ms on 1024² cells, 80 ms on 4096²)."""
        if not self.samples or self.last is None:
            raise ValueError("nothing was recorded")
        S = self.samples
        n = max(len(s["status"]) for s in S)
        M = len(sim.tasks)
        all_targets = sim.targets()
        ids = sorted({i for s in S for i in s["targets"]} | {i for i, _, _ in all_targets})
        col = {i: c for c, i in enumerate(ids)}
        task_of = {i: k for i, k, _ in all_targets}
        task_of.update({i: k for s in S for i, (k, _) in s["targets"].items()})
        T = len(S)
        pos = np.full((T, n, 2), np.nan)
        head = np.zeros((T, n))
        mode = np.full((T, n), Mode.INACTIVE, dtype=np.int8)
        status = np.full((T, n), Status.PENDING, dtype=np.int8)
        member = np.zeros((T, n, M), dtype=bool)
        tpos = np.full((T, len(ids), 2), np.nan)
        alt = np.full((T, n), np.nan) if S[0]["altitudes"] is not None else None
        for r, s in enumerate(S):
            if alt is not None:
                alt[r, : len(s["altitudes"])] = s["altitudes"]
            m = len(s["status"])
            pos[r, :m], head[r, :m], mode[r, :m] = s["positions"], s["headings"], s["mode"]
            status[r, :m], member[r, :m] = s["status"], s["membership"]
            for i, (_, p) in s["targets"].items():
                tpos[r, col[i]] = p
        extra = {}
        for name in sim.probes:
            rows = [np.asarray(s["extra"][name], dtype=float) for s in S]
            if rows[0].ndim == 0:
                extra[name] = np.array(rows)
            else:  # per agent: pad agents that did not exist yet with NaN
                out = np.full((T, n, *rows[0].shape[1:]), np.nan)
                for r, v in enumerate(rows):
                    out[r, : len(v)] = v
                extra[name] = out
        fs = self.last.fields
        return Result(
            scenario=sim.scenario,
            law="+".join(sorted({lw.name for lw in sim.laws})),
            time=np.array([s["time"] for s in S]),
            positions=pos,
            headings=head,
            cost=np.array([s["cost"] for s in S]),
            task_cost=np.array([s["task_cost"] for s in S]).reshape(T, M),
            mode=mode,
            status=status,
            membership=member,
            target_positions=tpos,
            target_task=np.array([task_of.get(i, 0) for i in ids], dtype=np.int64),
            final_desired=[d if handover else d.copy() for d in fs.desired],
            final_error=[e if handover else e.copy() for e in fs.error],
            wall_time_s=_time.perf_counter() - self.started,
            stopped_early=stopped_early,
            laws=list(sim.laws),
            groups=list(sim.groups),
            dt=sim.dt,
            duration=sim.duration,
            record_every=self.every,
            pf_methods=dict(sim.pf_counts),
            extra=extra,
            altitudes=alt,
        )


def _probe(sim: Simulator, state: SimState, ev: Evaluation) -> dict[str, Any]:
    ctx = sim.context
    return {name: f(ctx, state, ev) for name, f in sim.probes.items()}
