"""The live mission: one :class:`dfswarm.Simulator` stepped by the server, changed by a person.

Everything that touches the simulator goes through :class:`LiveMission` under its lock: the
server's loop calls :meth:`LiveMission.advance`; the API calls the edit methods, each of which
validates its payload (pydantic models, the scenario schema's messages), applies one mission
edit of :mod:`dfswarm.sim.edits` and pushes the closure that undoes it. Nothing here knows
about HTTP: bad input raises :class:`LiveError` with one line.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from ...core.tasks import DiskRegion, PolygonRegion, Target
from ...mission.spec import ControllerSpec
from ...sim.recorder import Recorder
from ...sim.simulator import SimulationError, Simulator
from ...sim.state import MODE_NAMES, STATUS_NAMES, Status
from .payloads import (
    MAX_AGENTS,
    MAX_LEVEL,
    MAX_POINTS,
    MAX_SPEED,
    AddAgents,
    LawEdit,
    LiveError,
    LoseAgents,
    RegionEdit,
    RunControl,
    TargetEdit,
    parse,
)

MAX_REGIONS = 2000  # region terms per task (every brush dab is one)
MAX_UNDO = 200
MAX_SAMPLES = 4000  # recorded samples; past this the recording keeps every other one


# --------------------------------------------------------------------------- the mission
class LiveMission:
    """A running mission: the simulator, its current state, the recording and the undo stack."""

    def __init__(self, scenario, *, max_agents: int = MAX_AGENTS, speed: float = 30.0) -> None:
        self.sim = Simulator(scenario)
        self.scenario = scenario
        self.max_agents = int(max_agents)
        if scenario.n_agents > self.max_agents:
            raise LiveError(f"the scenario has {scenario.n_agents} agents (at most {max_agents})")
        self.lock = threading.RLock()
        self.state = self.sim.reset()
        self.evaluation = self.sim.evaluate(self.state)
        self.recorder = Recorder(scenario.record_every)
        self.recorder.record(self.sim, self.state, self.evaluation, force=True)
        self.running = True
        self.speed = float(speed)  # steps per second
        self.version = 0  # bumped by every edit (frames carry it: "the edit is visible")
        self.error = ""  # the last simulation error (the run pauses on it)
        self._undo: list[tuple[str, Callable[[], None]]] = []
        x, y = scenario.grid.bounds
        self.max_brush = 0.25 * min(x[1] - x[0], y[1] - y[0])

    # ------------------------------------------------------------------ stepping
    def advance(self, steps: int = 1) -> None:
        """Step the mission (the run pauses on a simulation error instead of raising)."""
        with self.lock:
            for _ in range(steps):
                try:
                    self.state, _ = self.sim.step(self.state)
                    self.evaluation = self.sim.evaluate(self.state)
                except (SimulationError, ValueError, ArithmeticError) as exc:
                    # a run gone wrong (gains too large, say) pauses; undo or resume from here
                    self.running, self.error = False, " ".join(str(exc).split())
                    self.version += 1  # the next frame shows the pause
                    return
                self._record()

    def _record(self) -> None:
        rec = self.recorder
        rec.record(self.sim, self.state, self.evaluation)
        if len(rec.samples) > MAX_SAMPLES:  # a long session: keep every other sample
            rec.samples = rec.samples[::2]
            rec.every *= 2

    def _edited(self, label: str, undo: Callable[[], None]) -> int:
        """After an edit: re-evaluate (so the next frame shows it), remember how to undo it."""
        self._undo.append((label, undo))
        del self._undo[:-MAX_UNDO]
        return self._refresh()

    def _refresh(self) -> int:
        self.version += 1
        try:
            self.evaluation = self.sim.evaluate(self.state)
        except SimulationError as exc:
            self.running, self.error = False, str(exc)
        return self.version

    def run_control(self, data: Any) -> dict[str, Any]:
        c = parse(RunControl, data, "run")
        with self.lock:
            if c.action == "pause":
                self.running = False
            elif c.action == "resume":
                self.running, self.error = True, ""
            elif c.action == "step":
                self.running = False
                self.advance(c.steps)
            else:
                if c.speed is None:
                    raise LiveError("run: speed: missing required key (for action 'speed')")
                self.speed = c.speed
            return {
                "version": self._refresh(),
                "running": self.running,
                "speed": self.speed,
                "step": self.state.step,
            }

    # ------------------------------------------------------------------ targets and regions
    def _task(self, task, where: str) -> int:
        try:
            return self.sim._task_index(task)
        except KeyError as exc:
            raise LiveError(f"{where}: {exc.args[0]}") from None

    def _snapshot_tasks(self) -> Callable[[], None]:
        sim = self.sim
        tasks, ids = list(sim.tasks), [list(i) for i in sim.target_ids]

        def undo() -> None:
            sim.tasks[:] = tasks
            sim.target_ids = ids
            sim.engine.set_tasks(sim.tasks)
            sim.version += 1

        return undo

    def _point(self, p, where: str) -> tuple[float, float]:
        (x0, x1), (y0, y1) = self.sim.grid.bounds
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            raise LiveError(f"{where}: ({p[0]:g}, {p[1]:g}) is outside the domain")
        return float(p[0]), float(p[1])

    def edit_targets(self, data: Any) -> dict[str, Any]:
        e = parse(TargetEdit, data, "targets")
        with self.lock:
            k = self._task(e.task, "targets: task")
            targets = self.sim.tasks[k].targets
            if e.op in ("move", "remove"):
                if e.index is None:
                    raise LiveError(f"targets: index: missing required key (for op {e.op!r})")
                if e.index >= len(targets):
                    raise LiveError(
                        f"targets: index: {e.index} out of range ({len(targets)} targets)"
                    )
            if e.op in ("move", "add") and e.position is None:
                raise LiveError(f"targets: position: missing required key (for op {e.op!r})")
            undo = self._snapshot_tasks()
            if e.op == "move":
                self.sim.move_target(k, e.index, self._point(e.position, "targets: position"))
            elif e.op == "remove":
                self.sim.remove_target(k, e.index)
            else:
                fp = self._footprint(e.footprint, targets, "targets: footprint")
                pos = self._point(e.position, "targets: position")
                self.sim.add_target(k, Target(fp, pos))
            return {"version": self._edited(f"{e.op} target", undo)}

    def _footprint(self, name: str | None, targets, where: str):
        fps = self.scenario.footprints
        if name is None:  # like the task's first target, else the first footprint
            if targets:
                return targets[0].footprint
            if not fps:
                raise LiveError(f"{where}: missing required key")
            return next(iter(fps.values()))
        if name not in fps:
            raise LiveError(f"{where}: unknown footprint {name!r} (known: {', '.join(fps)})")
        return fps[name]

    def edit_regions(self, data: Any) -> dict[str, Any]:
        e = parse(RegionEdit, data, "regions")
        with self.lock:
            k = self._task(e.task, "regions: task")
            regions = self.sim.tasks[k].regions
            undo = self._snapshot_tasks()
            if e.op == "paint":
                pts, r = self._brush(e)
                if len(regions) + len(pts) > MAX_REGIONS:
                    raise LiveError(
                        f"regions: points: the task would have more than "
                        f"{MAX_REGIONS} region terms (erase some first)"
                    )
                for p in pts:
                    self.sim.add_region(k, DiskRegion(p, r, e.level))
                n = len(pts)
            elif e.op == "erase":
                pts, r = self._brush(e)
                hit = [i for i, reg in enumerate(regions) if _under(reg, pts, r)]
                for i in reversed(hit):
                    self.sim.remove_region(k, i)
                n = len(hit)
            elif e.op == "remove":
                if e.index is None or e.index >= len(regions):
                    raise LiveError(
                        f"regions: index: expected a region index below "
                        f"{len(regions)} (got {e.index})"
                    )
                self.sim.remove_region(k, e.index)
                n = 1
            else:
                self.sim.add_region(k, self._region(e))
                n = 1
            if n == 0:
                return {"version": self.version, "changed": 0}
            return {"version": self._edited(f"{e.op} regions", undo), "changed": n}

    def _brush(self, e: RegionEdit) -> tuple[list[tuple[float, float]], float]:
        if e.points is None:
            raise LiveError(f"regions: points: missing required key (for op {e.op!r})")
        if e.radius is None:
            raise LiveError(f"regions: radius: missing required key (for op {e.op!r})")
        if e.radius > self.max_brush:
            raise LiveError(
                f"regions: radius: must be <= {self.max_brush:g} (a quarter of "
                f"the domain) (got {e.radius:g})"
            )
        pts = [self._point(p, f"regions: points[{i}]") for i, p in enumerate(e.points)]
        return pts, float(e.radius)

    def _region(self, e: RegionEdit):
        if e.shape == "disk":
            if e.center is None or e.radius is None:
                raise LiveError("regions: a disk region needs center and radius")
            return DiskRegion(self._point(e.center, "regions: center"), e.radius, e.level)
        if e.vertices is None:
            raise LiveError("regions: vertices: missing required key (for a polygon)")
        v = [self._point(p, f"regions: vertices[{i}]") for i, p in enumerate(e.vertices)]
        return PolygonRegion(np.asarray(v), e.level)

    # ------------------------------------------------------------------ agents
    def edit_agents(self, data: Any) -> dict[str, Any]:
        op = data.get("op") if isinstance(data, dict) else None
        if op == "lose":
            return self._lose(parse(LoseAgents, data, "agents"))
        if op != "add":
            raise LiveError(f"agents: op: must be 'add' or 'lose' (got {op!r})")
        return self._add(parse(AddAgents, data, "agents"))

    def _add(self, a: AddAgents) -> dict[str, Any]:
        sim = self.sim
        with self.lock:
            n0, g0 = self.state.n_agents, len(sim.groups)
            if n0 + len(a.positions) > self.max_agents:
                raise LiveError(
                    f"agents: positions: the swarm would have "
                    f"{n0 + len(a.positions)} agents (at most {self.max_agents})"
                )
            pos = [self._point(p, f"agents: positions[{i}]") for i, p in enumerate(a.positions)]
            tasks = self._taskmap(a)
            law = None
            if a.controller is not None:
                law = self._law(a.controller, sim.laws[0], "agents: controller")
            template = sim.groups[0]
            speed = a.max_speed if a.max_speed is not None else template.max_speed
            try:
                self.state = sim.add_agents(
                    self.state,
                    pos,
                    tasks=tasks,
                    law=law or sim.laws[0],
                    max_speed=speed,
                    headings=a.headings,
                    name=a.name or "added",
                )
            except ValueError as exc:
                raise LiveError(f"agents: {exc}") from None

            def undo() -> None:
                s = self.state
                self.state = s.replace(
                    positions=s.positions[:n0],
                    headings=s.headings[:n0],
                    velocities=s.velocities[:n0],
                    status=s.status[:n0],
                    group=s.group[:n0],
                    taskmaps=s.taskmaps[:n0],
                    primary=s.primary[:n0],
                    law_states=s.law_states[:g0],
                )
                del sim.groups[g0:], sim.laws[g0:], sim.vehicles[g0:]
                sim.version += 1

            added = list(range(n0, self.state.n_agents))
            return {"version": self._edited("add agents", undo), "agents": added}

    def _taskmap(self, a: AddAgents) -> dict:
        names = [t.name for t in self.sim.tasks]
        if a.footprint is not None and a.tasks is not None:
            raise LiveError("agents: footprint: give either footprint or tasks, not both")
        if a.footprint is not None:
            if len(names) > 1:
                raise LiveError(
                    f"agents: footprint: this mission has {len(names)} tasks: give "
                    "tasks = {task name: footprint name} instead"
                )
            return {names[0]: self._footprint(a.footprint, (), "agents: footprint")}
        if a.tasks is None:  # like the first group
            return self.sim.groups[0].task_footprints(names[0])
        out = {}
        for task, fp in a.tasks.items():
            if task not in names:
                raise LiveError(f"agents: tasks: unknown task {task!r} (known: {', '.join(names)})")
            out[task] = self._footprint(fp, (), f"agents: tasks.{task}")
        return out

    def _lose(self, a: LoseAgents) -> dict[str, Any]:
        with self.lock:
            n = self.state.n_agents
            bad = [i for i in a.agents if i >= n]
            if bad:
                raise LiveError(f"agents: agents: no agent {bad[0]} ({n} agents)")
            st = self.state.status
            was = [i for i in a.agents if st[i] == Status.ACTIVE]
            self.state = self.sim.lose_agents(self.state, was)

            def undo() -> None:
                status = self.state.status.copy()
                status[was] = Status.ACTIVE
                self.state = self.state.replace(status=status)

            return {"version": self._edited("lose agents", undo), "lost": was}

    # ------------------------------------------------------------------ laws
    def _law(self, c: ControllerSpec, base, where: str):
        from ...sim.laws import law_settings, make_law

        gains = {k: v for k, v in law_settings(base).items() if v is not None}
        gains.update({k: getattr(c, k) for k in c.model_fields_set if k not in ("law", "group")})
        try:
            return make_law(c.law or base.name, **gains)
        except ValueError as exc:
            raise LiveError(f"{where}: {exc}") from None

    def set_law(self, data: Any) -> dict[str, Any]:
        c = parse(LawEdit, data, "law")
        sim = self.sim
        with self.lock:
            groups = range(len(sim.laws)) if c.group is None else [c.group]
            if c.group is not None and c.group >= len(sim.laws):
                raise LiveError(f"law: group: no group {c.group} ({len(sim.laws)} groups)")
            old = list(sim.laws)
            for gi in groups:
                try:
                    sim.set_law(self._law(c, sim.laws[gi], "law"), group=gi)
                except ValueError as exc:  # a law what the agents know cannot serve
                    for gj, lw in enumerate(old):
                        if sim.laws[gj] is not lw:
                            sim.set_law(lw, group=gj)
                    raise LiveError(f"law: {exc}") from None

            def undo() -> None:
                for gi, lw in enumerate(old[: len(sim.laws)]):
                    if sim.laws[gi] is not lw:
                        sim.set_law(lw, group=gi)

            return {"version": self._edited("law", undo)}

    # ------------------------------------------------------------------ undo
    def undo(self) -> dict[str, Any]:
        with self.lock:
            if not self._undo:
                raise LiveError("undo: nothing to undo")
            label, fn = self._undo.pop()
            fn()
            return {"version": self._refresh(), "undone": label}

    # ------------------------------------------------------------------ reading
    def describe(self) -> dict[str, Any]:
        """The whole live state as JSON-ready data (GET /api/state)."""
        with self.lock:
            sim, s, ev = self.sim, self.state, self.evaluation
            g = sim.grid
            pos = np.round(s.positions, 6).astype(object)
            pos[np.isnan(s.positions)] = None  # JSON null: not placed yet
            tasks = []
            for k, task in enumerate(sim.tasks):
                tasks.append(
                    {
                        "name": task.name,
                        "cost": float(ev.task_cost[k]),
                        "targets": [
                            {
                                "id": i,
                                "position": [float(v) for v in tg.position_at(s.time)],
                                "support": float(tg.footprint.support),
                            }
                            for i, tg in zip(sim.target_ids[k], task.targets, strict=True)
                        ],
                        "regions": [_region_json(r) for r in task.regions],
                    }
                )
            return {
                "name": self.scenario.name,
                "step": s.step,
                "time": s.time,
                "dt": sim.dt,
                "running": self.running,
                "speed": self.speed,
                "version": self.version,
                "error": self.error,
                "cost": float(ev.cost),
                "domain": {"bounds": [list(b) for b in g.bounds], "shape": list(g.shape)},
                "agents": {
                    "count": s.n_agents,
                    "active": int(s.active.sum()),
                    "positions": pos.tolist(),
                    "headings": np.round(s.headings, 6).tolist(),
                    "status": [STATUS_NAMES[int(v)] for v in s.status],
                    "mode": [MODE_NAMES[int(v)] for v in ev.mode],
                    "group": s.group.tolist(),
                    "support": [_support(tm) for tm in s.taskmaps],
                },
                "groups": [
                    {"name": gr.name, "law": lw.name, "gains": lw.gains()}
                    for gr, lw in zip(sim.groups, sim.laws, strict=True)
                ],
                "tasks": tasks,
                "footprints": sorted(self.scenario.footprints),
                "undo": [label for label, _ in self._undo[-10:]],
                "limits": {
                    "max_agents": self.max_agents,
                    "max_brush": self.max_brush,
                    "max_points": MAX_POINTS,
                    "max_level": MAX_LEVEL,
                    "max_speed": MAX_SPEED,
                },
                # drawn by the page when a mission has them (other modules may add them)
                "keep_out": [_region_json(z) for z in getattr(self.scenario, "keep_out", ())],
                "comm_radius": getattr(self.scenario, "comm_radius", None),
            }

    def probe(self, x: float, y: float) -> dict[str, Any]:
        """D* and E of every task at the cell containing (x, y)."""
        with self.lock:
            g = self.sim.grid
            self._point((x, y), "probe")
            ox, oy = g.origin
            i = min(g.nx - 1, max(0, int(round((x - ox) / g.dx))))
            j = min(g.ny - 1, max(0, int(round((y - oy) / g.dy))))
            f = self.evaluation.fields
            return {
                "dstar": [float(d[i, j]) for d in f.desired],
                "error": [float(e[i, j]) for e in f.error],
            }

    def result(self):
        """The live run so far as a :class:`dfswarm.Result` (for the recording)."""
        with self.lock:
            rec = self.recorder
            if not rec.samples or rec.samples[-1]["time"] != self.state.time:
                rec.record(self.sim, self.state, self.evaluation, force=True)
            return rec.result(self.sim, stopped_early=not self.sim.finished(self.state))


def _under(region, pts, r: float) -> bool:
    """True when a disk's centre or a polygon's centroid lies under the brush."""
    if isinstance(region, DiskRegion):
        c = np.asarray(region.center)
    elif isinstance(region, PolygonRegion):
        c = np.asarray(region.vertices, float).mean(axis=0)
    else:
        return False
    return bool((np.hypot(*(np.asarray(pts) - c).T) <= r).any())


def _region_json(r) -> dict[str, Any]:
    if hasattr(r, "center") and hasattr(r, "radius"):
        return {
            "shape": "disk",
            "center": [float(v) for v in r.center],
            "radius": float(r.radius),
            "level": float(getattr(r, "level", 1.0)),
        }
    if hasattr(r, "vertices"):
        return {
            "shape": "polygon",
            "vertices": np.asarray(r.vertices, float).tolist(),
            "level": float(getattr(r, "level", 1.0)),
        }
    return {"shape": "raster", "level": float(getattr(r, "level", 1.0))}


def _support(taskmap) -> float:
    return max((float(fp.support) for fp in taskmap.values()), default=0.0)
