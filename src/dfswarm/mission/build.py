"""Build :mod:`dfswarm.scenario` objects from a validated spec, checking what types cannot."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from ..core.footprints import FOOTPRINTS, Footprint
from ..core.grid import Grid
from ..core.tasks import (
    DiskRegion,
    HingePenalty,
    PolygonRegion,
    RasterRegion,
    Schedule,
    Target,
    Task,
)
from ..sim.information import Communication
from ..sim.laws import Law, make_law
from ..sim.scenario import AgentGroup, Event, RandomLosses, Scenario
from ..sim.simulator import MAX_STEPS
from .build_aerial import AerialInputs, TerrainInput
from .build_files import FileInputs, TableFiles
from .build_safety import SafetyInputs
from .geo import export_settings, frame_of
from .geo_files import is_geotiff, raster_values, resolve
from .plugins import require, validate_params
from .spec import (
    _REGION_COMMON,
    _REGION_KEYS,
    ANGLE,
    LEVEL,
    MAX_CELLS,
    MAX_EXTENT,
    AgentSpec,
    ControllerSpec,
    FootprintSpec,
    Invalid,
    Loc,
    RegionSpec,
    ScenarioSpec,
    TargetSpec,
    TaskSettings,
    _show,
    given,
)

_T = TypeVar("_T")


def _given(value: _T | None) -> _T:
    """A key the shape requires (checked just before, from the spec's ``_*_REQUIRED``)."""
    assert value is not None
    return value


class Builder(FileInputs, SafetyInputs, AerialInputs, TerrainInput):
    """Builds the Scenario objects from a validated spec, checking what types cannot."""

    def __init__(self, spec: ScenarioSpec, source: str, base: Path) -> None:
        self.spec, self.source, self.base = spec, source, base

    # ---------------------------------------------------------------- top level
    def build(self) -> Scenario:
        self.geo = frame_of(self.spec)  # None: a mission in plain metres, built as always
        self.grid = self._grid()
        if self.geo is not None:  # lonlat keys and layers become the metric tables of today
            self.spec = resolve(self.spec, self.geo, self.grid, self.base)
        s = self.spec
        sim = s.simulation
        if sim.dt > sim.duration > 0:
            raise Invalid(
                ("simulation", "dt"),
                f"must not exceed the duration {sim.duration!r} (got {sim.dt!r}): "
                "the run would take no step",
            )
        if sim.duration / sim.dt > MAX_STEPS:
            raise Invalid(
                ("simulation", "dt"),
                f"the run would take {sim.duration / sim.dt:.3g} steps (at most {MAX_STEPS:,})",
            )
        self.footprints = {n: self._footprint(n, f) for n, f in s.footprints.items()}
        self.tasks = self._tasks()
        self.task_names = [t.name for t in self.tasks]
        self._finite_cost()
        self.served: set[str] = set()
        law = self._law(s.controller, None, ("controller",))
        groups = [self._group(g, ("agents", i)) for i, g in enumerate(s.agents)]
        events = self._events(sum(len(g) for g in groups))
        for k, name in enumerate(self.task_names):
            if name not in self.served:
                loc: Loc = ("tasks", k) if s.tasks is not None else ("agents",)
                raise Invalid(loc, f"no agent group serves task {name!r}")
        safety = self._safety(groups, events)
        terrain = self._terrain(any(g.altitudes is not None for g in groups))
        losses = None
        if s.losses is not None:
            losses = RandomLosses(s.losses.rate, s.losses.seed, s.losses.start)
        name = s.name or (Path(self.source).stem if not self.source.startswith("<") else "")
        try:
            sc = Scenario(
                grid=self.grid,
                agents=groups,
                tasks=self.tasks,
                law=law,
                dt=sim.dt,
                duration=sim.duration,
                stop_tolerance=sim.stop_tolerance,
                events=events,
                random_losses=losses,
                communication=self._communication(),
                name=name or "scenario",
                footprints=self.footprints,
                source=self.source,
                notes=s.description,
                record_every=sim.record_every,
                safety=safety,
                geo=self._geo_attrs(groups, events),
                controller=s.controller.gains(),
                terrain=terrain,
            )
        except ValueError as exc:
            raise Invalid((), str(exc)) from None
        self._knowledge(sc)
        return sc

    def _geo_attrs(self, groups, events) -> dict[str, Any] | None:
        """The georeference and the ``[agents.export]`` settings, as plain data for the run's
        files (the simulator never reads them)."""
        counts = [len(g) for g in groups] + [len(e.add) for e in events if e.add is not None]
        agents = export_settings(self.spec, counts)
        if self.geo is None and agents is None:
            return None
        frame = self.geo.attrs() if self.geo is not None else {}
        return {"crs": None, "crs_wkt": None, "origin": None, "frame": None, **frame,
                "agents": agents}  # fmt: skip

    def _knowledge(self, sc: Scenario) -> None:
        """Refuse laws or footprints the knowledge model cannot serve (as the simulator would)."""
        from ..sim.information import knowledge_model

        fps = [fp for g in sc.all_groups() for fp in g.task_footprints(sc.task_names[0]).values()]
        try:
            knowledge_model(sc.communication).check(sc.laws(), fps)
        except ValueError as exc:
            raise Invalid(("communication", "knowledge"), str(exc)) from None

    def _communication(self) -> Communication | None:
        c = self.spec.communication
        if c is None:
            return None
        inf = math.inf
        return Communication(c.knowledge, inf if c.range is None else c.range, c.loss, c.delay,
                             c.period, inf if c.max_age is None else c.max_age, c.seed,
                             c.accuracy)  # fmt: skip

    def _grid(self) -> Grid:
        d = self.spec.domain
        for axis, (lo, hi) in zip("xy", d.bounds, strict=True):
            if max(abs(lo), abs(hi)) > MAX_EXTENT:  # before any arithmetic: hi - lo may overflow
                raise Invalid(
                    ("domain", "bounds"),
                    f"{axis} bounds must lie within ±{MAX_EXTENT:g} (got {_show(d.bounds)})",
                )
            if not lo < hi:
                raise Invalid(
                    ("domain", "bounds"),
                    f"{axis}min must be < {axis}max (got {_show(d.bounds)})",
                )
        size = min(hi - lo for lo, hi in d.bounds)
        if d.spacing > size:
            raise Invalid(
                ("domain", "spacing"), f"must not exceed the box size {size:g} (got {d.spacing!r})"
            )
        grid = Grid(((d.bounds[0][0], d.bounds[0][1]), (d.bounds[1][0], d.bounds[1][1])), d.spacing)
        if grid.size > MAX_CELLS:  # Grid only counts cells (Python ints): nothing is allocated
            raise Invalid(
                ("domain", "spacing"),
                f"too fine: {grid.size:.3g} cells (at most {MAX_CELLS:,}) (got {d.spacing!r})",
            )
        return grid

    def _inside(self, points: npt.ArrayLike, loc: Loc) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        ok = self.grid.contains(p)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            b = [list(r) for r in self.grid.bounds]
            raise Invalid(
                (*loc, i), f"outside the domain {_show(b, 200)} (got {_show(list(p[i]))})"
            )
        return p

    # ---------------------------------------------------------------- footprints
    def _footprint(self, name: str, f: FootprintSpec) -> Footprint:
        """The registered shape's footprint from its table (keys, values, files checked)."""
        loc: Loc = ("footprints", name)
        shape = FOOTPRINTS[f.shape]
        what = f"a {f.shape!r} footprint"
        values = validate_params(shape.params, f.params(), loc, what)
        require(shape.params, values, loc, what)
        self._within_domain(values.get("radius"), (*loc, "radius"))
        files = TableFiles(self, values, loc)
        try:
            return shape.build(values, files)
        except Invalid:
            raise
        except ValueError as exc:
            raise Invalid(files.failed or loc, str(exc)) from None

    def _finite_cost(self) -> None:
        """Refuse a task whose cost is infinite or vanishes from the start: D* peaks at about
        the largest target amplitude (or region level) and one cell alone then costs
        peak^p · cell area, which must neither overflow nor underflow."""
        top = math.log(np.finfo(float).max)
        bottom = math.log(np.finfo(float).tiny)
        for k, task in enumerate(self.tasks):
            peaks = [tg.footprint.peak for tg in task.targets]
            peaks += [r.level for r in task.regions]
            peak = max([float(x) for x in peaks if x > 0], default=0.0)
            p = task.penalty.power
            if peak > 0 and p * math.log(peak) + math.log(self.grid.cell_area) > top:
                loc: Loc = ("tasks", k) if self.spec.tasks is not None else ("task",)
                raise Invalid(
                    (*loc, "penalty_power"),
                    f"the cost is infinite at t = 0: D* reaches {peak:.3g} and "
                    f"{peak:.3g}^{p:g} overflows (lower the target amplitudes or penalty_power)",
                )
            if peak > 0 and p * math.log(peak) + math.log(self.grid.cell_area) < bottom:
                loc = ("tasks", k) if self.spec.tasks is not None else ("task",)
                raise Invalid(
                    (*loc, "penalty_power"),
                    f"the cost vanishes at t = 0: D* reaches at most {peak:.3g} and "
                    f"{peak:.3g}^{p:g} · cell area underflows to 0 (raise the target amplitudes "
                    "or lower penalty_power)",
                )

    def _named_footprint(self, name: str, loc: Loc) -> Footprint:
        if name not in self.footprints:
            known = ", ".join(sorted(self.footprints)) or "none defined"
            raise Invalid(loc, f"unknown footprint {name!r} (known: {known})")
        return self.footprints[name]

    # ---------------------------------------------------------------- tasks
    def _tasks(self) -> list[Task]:
        s = self.spec
        if s.tasks is None:
            settings = s.task or TaskSettings()
            targets, regions = s.targets or [], s.regions or []
            if not targets and not regions:
                raise Invalid(
                    ("targets",),
                    "the task needs at least one [[targets]] or [[regions]] table (none given)",
                )
            return [self._task(settings, targets, regions, ("task",), (), ())]
        for key in ("targets", "regions", "task"):
            if getattr(s, key) is not None:
                raise Invalid(
                    (key,),
                    "cannot be combined with [[tasks]] (put it inside each [[tasks]] table)",
                )
        seen: dict[str, int] = {}
        tasks = []
        for k, t in enumerate(s.tasks):
            loc: Loc = ("tasks", k)
            if t.name in seen:
                raise Invalid(
                    (*loc, "name"), f"duplicate task name {t.name!r} (tasks[{seen[t.name]}])"
                )
            seen[t.name] = k
            if not t.targets and not t.regions:
                raise Invalid(loc, f"task {t.name!r} needs at least one target or region")
            tasks.append(self._task(t, t.targets, t.regions, loc, loc, loc))
        return tasks

    def _task(self, settings, targets, regions, loc: Loc, tloc: Loc, rloc: Loc) -> Task:
        tg = [x for i, t in enumerate(targets) for x in self._targets(t, (*tloc, "targets", i))]
        rg = [self._region(r, (*rloc, "regions", i)) for i, r in enumerate(regions)]
        sigma = self._sigma(settings.sigma, (*loc, "sigma"))
        try:
            return Task(
                settings.name, tg, rg, settings.weight, HingePenalty(settings.penalty_power), sigma
            )
        except ValueError as exc:
            raise Invalid(loc, str(exc)) from None

    def _sigma(self, value: Any, loc: Loc) -> float | np.ndarray:
        if isinstance(value, str) and value:
            img = self._image(value, loc)
            return RasterRegion(img, 1.0).values(self.grid)
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise Invalid(loc, f"expected a number >= 0 or an image file name (got {_show(value)})")
        if not math.isfinite(value):
            raise Invalid(loc, f"must be a finite number (got {_show(value)})")
        if value < 0:
            raise Invalid(loc, f"must be >= 0 (got {_show(value)})")
        if value > LEVEL.le:
            raise Invalid(loc, f"must be <= {LEVEL.le:g} (got {_show(value)}): {LEVEL.why}")
        return float(value)

    def _schedule(self, spec: TargetSpec | RegionSpec, loc: Loc) -> Schedule:
        appear = -math.inf if spec.appear is None else spec.appear
        vanish = math.inf if spec.vanish is None else spec.vanish
        if not vanish > appear:
            raise Invalid((*loc, "vanish"), f"must be > appear ({appear!r}) (got {vanish!r})")
        return Schedule(appear, vanish)

    def _targets(self, t: TargetSpec, loc: Loc) -> list[Target]:
        fp = self._named_footprint(t.footprint, (*loc, "footprint"))
        sched = self._schedule(t, loc)
        if t.waypoints is not None:
            for key in ("positions", "velocity"):
                if getattr(t, key) is not None:
                    raise Invalid(
                        (*loc, key), "cannot be combined with waypoints (they set the path)"
                    )
            w = np.asarray(t.waypoints, dtype=float)
            self._inside(w[:, 1:].tolist(), (*loc, "waypoints"))
            bad = np.flatnonzero(np.diff(w[:, 0]) <= 0)
            if len(bad):
                i = int(bad[0]) + 1
                t1, t0 = float(w[i, 0]), float(w[i - 1, 0])
                raise Invalid(
                    (*loc, "waypoints", i), f"times must increase (got t = {t1!r} after {t0!r})"
                )
            return [Target(fp, tuple(w[0, 1:]), waypoints=w, heading=t.heading, schedule=sched)]
        if t.positions is None:
            raise Invalid((*loc, "positions"), "missing required key (or give waypoints)")
        pts = self._inside(t.positions, (*loc, "positions"))
        vel = (0.0, 0.0) if t.velocity is None else (t.velocity[0], t.velocity[1])
        return [
            Target(fp, (float(x), float(y)), vel, heading=t.heading, schedule=sched) for x, y in pts
        ]

    def _region(self, r: RegionSpec, loc: Loc):
        allowed = _REGION_KEYS[r.shape]
        for key in given(r):
            if key != "shape" and key not in allowed and key not in _REGION_COMMON:
                keys = ", ".join((*allowed, *_REGION_COMMON))
                raise Invalid((*loc, key), f"unknown key for a {r.shape!r} region (keys: {keys})")
        required = {"disk": ("center", "radius"), "polygon": ("vertices",), "raster": ("file",)}
        for key in required[r.shape]:
            if getattr(r, key) is None:
                raise Invalid((*loc, key), f"missing required key (for a {r.shape!r} region)")
        sched = self._schedule(r, loc)
        if r.shape == "raster" and self.geo is not None and is_geotiff(r.file):
            if r.bounds is not None:
                raise Invalid((*loc, "bounds"), "a GeoTIFF region places itself (no bounds)")
            img = raster_values(r, self.geo, self.grid, self.base, loc)
            return RasterRegion(img, r.level, self.grid.bounds, sched)
        for key in ("band", "resampling", "scale"):
            if getattr(r, key) is not None:
                raise Invalid((*loc, key), "only for a GeoTIFF (.tif) in a georeferenced mission")
        if r.shape == "disk":
            center = _given(r.center)
            return DiskRegion((center[0], center[1]), _given(r.radius), r.level, sched)
        if r.shape == "polygon":
            return PolygonRegion(np.asarray(r.vertices, dtype=float), r.level, sched)
        bounds = None
        if r.bounds is not None:
            (x0, x1), (y0, y1) = r.bounds
            if not (x0 < x1 and y0 < y1):
                raise Invalid((*loc, "bounds"), f"min must be < max (got {_show(r.bounds)})")
            bounds = ((x0, x1), (y0, y1))
        img = self._image(_given(r.file), (*loc, "file"))
        return RasterRegion(img, r.level, bounds, sched)

    # ---------------------------------------------------------------- agents and laws
    def _within_domain(self, value: float | None, loc: Loc) -> None:
        """Refuse a radius larger than the domain's diagonal: it reaches no further than the
        diagonal would, and only costs time and memory."""
        (x0, x1), (y0, y1) = self.grid.bounds
        diagonal = math.hypot(x1 - x0, y1 - y0)
        if value is not None and value > diagonal:
            raise Invalid(
                loc,
                f"larger than the domain (got {value:g}): at most its diagonal {diagonal:.4g}, "
                "which already reaches every cell",
            )

    def _law(self, c: ControllerSpec, top: ControllerSpec | None, loc: Loc) -> Law:
        gains = c.gains()
        self._within_domain(gains.get("neighborhood"), (*loc, "neighborhood"))
        name = c.law
        if top is not None:  # a group's own gains, falling back to the mission's
            gains = {**top.gains(), **gains}
            name = name or top.law
        try:
            return make_law(name or "switching", **gains)
        except ValueError as exc:
            raise Invalid(loc, str(exc)) from None

    def _taskmap(
        self, footprint: str | None, tasks: Mapping[str, str] | None, loc: Loc
    ) -> dict[str, Footprint]:
        """Task name → DF, from either ``footprint`` (one task) or ``tasks``."""
        if footprint is not None and tasks is not None:
            raise Invalid((*loc, "footprint"), "give either footprint or tasks, not both")
        if footprint is not None:
            if len(self.task_names) > 1:
                raise Invalid(
                    (*loc, "footprint"),
                    f"this file has {len(self.task_names)} tasks: give "
                    "tasks = {task name = footprint name} instead",
                )
            return {self.task_names[0]: self._named_footprint(footprint, (*loc, "footprint"))}
        if tasks is None:
            raise Invalid(
                (*loc, "footprint"), "missing required key (or tasks = {task = footprint})"
            )
        if not tasks:
            raise Invalid((*loc, "tasks"), "must not be empty")
        out = {}
        for task, fp in tasks.items():
            if task not in self.task_names:
                known = ", ".join(self.task_names)
                raise Invalid((*loc, "tasks", task), f"unknown task {task!r} (known: {known})")
            out[task] = self._named_footprint(fp, (*loc, "tasks", task))
        return out

    def _primary(self, primary: str | None, taskmap: Mapping[str, Footprint], loc: Loc) -> None:
        if primary is not None and primary not in taskmap:
            raise Invalid(
                (*loc, "primary"),
                f"{primary!r} is not one of this group's tasks ({', '.join(taskmap)})",
            )

    def _group(self, g: AgentSpec, loc: Loc) -> AgentGroup:
        taskmap = self._taskmap(g.footprint, g.tasks, loc)
        self.served.update(taskmap)
        self._primary(g.primary, taskmap, loc)
        for task in g.weights or {}:
            if task not in taskmap:
                raise Invalid(
                    (*loc, "weights", task),
                    f"{task!r} is not one of this group's tasks ({', '.join(taskmap)})",
                )
        if g.positions is None:
            raise Invalid((*loc, "positions"), "missing required key (or lonlat, on a map)")
        pos = self._inside(g.positions, (*loc, "positions"))
        headings = self._headings(g.headings, len(pos), (*loc, "headings"))
        law = None
        if g.controller is not None:
            law = self._law(g.controller, self.spec.controller, (*loc, "controller"))
        vehicle = None
        if g.vehicle is not None:
            vehicle = self._vehicle(g.vehicle, g.max_speed, (*loc, "vehicle"))
        altitudes, alt_limits = self._altitudes(g, len(pos), taskmap, loc)
        try:
            return AgentGroup(
                positions=pos,
                footprints=taskmap,
                law=law,
                max_speed=g.max_speed,
                headings=headings,
                primary=g.primary,
                weights=g.weights,
                name=g.name,
                vehicle=vehicle,
                altitudes=altitudes,
                altitude_limits=alt_limits,
                altitude_gain=g.altitude_gain,
            )
        except ValueError as exc:
            raise Invalid(loc, str(exc)) from None

    def _headings(self, value: Any, n: int, loc: Loc) -> np.ndarray | None:
        if value is None:
            return None
        values = value if isinstance(value, list) else [value]
        for i, v in enumerate(values):
            where = (*loc, i) if isinstance(value, list) else loc
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise Invalid(where, f"expected a number (got {_show(v)})")
            if not math.isfinite(v):
                raise Invalid(where, f"must be a finite number (got {_show(v)})")
            if abs(v) > ANGLE.le:
                raise Invalid(where, f"must lie within ±{ANGLE.le:g} (got {_show(v)}): {ANGLE.why}")
        if isinstance(value, list) and len(values) != n:
            raise Invalid(
                loc, f"expected one number or {n} (one per agent) (got {len(values)} numbers)"
            )
        return np.asarray(values, dtype=float)

    # ---------------------------------------------------------------- events
    def _events(self, n_initial: int) -> list[Event]:
        specs = self.spec.events
        duration = self.spec.simulation.duration
        for i, e in enumerate(specs):
            if not 0.0 <= e.time <= duration:
                raise Invalid(
                    ("events", i, "time"),
                    f"must lie within the run [0, {duration:g}] (got {e.time!r})",
                )
            if not e.lose and e.add is None and e.reassign is None:
                raise Invalid(("events", i), "needs at least one of lose, add or reassign")
        # agents added by events are numbered after the file's groups, in event time order
        # (Scenario sorts its events the same way: a stable sort by time)
        order = sorted(range(len(specs)), key=lambda i: specs[i].time)
        joined = {a: -1 for a in range(n_initial)}  # agent -> rank of the event that adds it
        added: dict[int, AgentGroup] = {}
        n = n_initial
        for rank, i in enumerate(order):
            if specs[i].add is not None:
                group = self._group(specs[i].add, ("events", i, "add"))
                added[i] = group
                joined.update({a: rank for a in range(n, n + len(group))})
                n += len(group)
        lost: dict[int, int] = {}  # agent -> file index of the event that loses it
        events = []
        for rank, i in enumerate(order):
            e = specs[i]
            loc: Loc = ("events", i)
            for j, a in enumerate(e.lose):
                self._present(a, rank, i, n, joined, lost, order, (*loc, "lose", j), same=False)
                lost[a] = i
            taskmap, agents, primary = None, (), None
            if e.reassign is not None:
                r, rl = e.reassign, (*loc, "reassign")
                for j, a in enumerate(r.agents):
                    self._present(a, rank, i, n, joined, lost, order, (*rl, "agents", j), same=True)
                taskmap = self._taskmap(r.footprint, r.tasks, rl)
                self.served.update(taskmap)
                self._primary(r.primary, taskmap, rl)
                agents, primary = tuple(r.agents), r.primary
            events.append(
                Event(
                    e.time,
                    lose=tuple(e.lose),
                    add=added.get(i),
                    reassign=agents,
                    tasks=taskmap,
                    primary=primary,
                )
            )
        return events

    def _present(self, a, rank, i, n, joined, lost, order, loc: Loc, same: bool) -> None:
        """Agent ``a`` exists, has joined by event ``i`` (of time rank ``rank``), not lost."""
        specs = self.spec.events
        if a >= n:
            raise Invalid(loc, f"no agent {a} (the mission has {n} agents, numbered 0 to {n - 1})")
        r = joined[a]
        # within one event, losses act before additions and additions before reassignments
        if r > rank or (r == rank and not same):
            j = order[r]
            raise Invalid(
                loc,
                f"agent {a} only joins at t = {specs[j].time:g} (events[{j}].add), "
                f"not before this event",
            )
        if a in lost:
            j = lost[a]
            raise Invalid(loc, f"agent {a} is already lost at t = {specs[j].time:g} (events[{j}])")

    # ---------------------------------------------------------------- vehicles and safety
