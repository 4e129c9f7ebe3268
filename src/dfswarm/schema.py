"""Scenario files (TOML): the schema, its validation and the loader that builds a Scenario.

Loading is two stages. Pydantic models check structure and types: every table is strict
(unknown keys refused), numbers must be finite, a string is never read as a number. Then the
semantic checks that need the whole file (names exist, points lie in the domain, events fall
within the run, lost agents exist and have joined, every task is served) run while the
:mod:`dfswarm.scenario` objects are built. Any problem raises :class:`ScenarioError` with
exactly one line naming the file, the key path and the problem::

    mission.toml: footprints.sensor.sigma: must be > 0 (got -1.0)

The format itself is documented in the README ("Scenario files").
"""

from __future__ import annotations

import datetime
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import PydanticCustomError

from .footprints import DiskFootprint, Footprint, GaussianFootprint, RasterFootprint, load_raster
from .grid import Grid
from .laws import Law, make_law
from .scenario import AgentGroup, Event, RandomLosses, Scenario
from .tasks import (
    DiskRegion,
    HingePenalty,
    PolygonRegion,
    RasterRegion,
    Schedule,
    Target,
    Task,
)

MAX_CELLS = 100_000_000  # 800 MB per float field: past this a run cannot fit in memory
MAX_STEPS = 10_000_000

Loc = tuple[str | int, ...]


class ScenarioError(ValueError):
    """A scenario that cannot be used: one line naming the file, the key and the problem.

    ``file``, ``key`` and ``problem`` hold the three parts (``key`` may be empty).
    """

    def __init__(self, file: str, key: str = "", problem: str = "") -> None:
        self.file, self.key = file, key
        self.problem = " ".join(str(problem).split())  # one line, whatever the cause said
        parts = [p for p in (file, key, self.problem) if p]
        super().__init__(": ".join(parts))


class _Invalid(Exception):
    """A problem at a key path, raised while building; becomes a ScenarioError."""

    def __init__(self, loc: Loc, problem: str) -> None:
        super().__init__(problem)
        self.loc, self.problem = loc, problem


# --------------------------------------------------------------------------- the schema
def _exactly(n: int, what: str):
    def check(v: list) -> list:
        if len(v) != n:
            raise PydanticCustomError("length", "expected {what}", {"what": what})
        return v

    return AfterValidator(check)


Number = float  # strict: int accepted, bool and str refused, inf/nan refused
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Index = Annotated[int, Field(ge=0)]
Name = Annotated[str, Field(min_length=1)]
Point = Annotated[list[float], _exactly(2, "a point [x, y]")]
Points = Annotated[list[Point], Field(min_length=1)]
Interval = Annotated[list[float], _exactly(2, "[min, max]")]
Bounds = Annotated[list[Interval], _exactly(2, "[[xmin, xmax], [ymin, ymax]]")]
Waypoint = Annotated[list[float], _exactly(3, "a row [t, x, y]")]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class DomainSpec(_Table):
    bounds: Bounds
    spacing: Positive


class FootprintSpec(_Table):
    shape: Literal["gaussian", "disk", "raster"]
    amplitude: Positive = 1.0
    sigma: Positive | None = None
    radius: Positive | None = None
    edge: Positive | None = None
    file: Name | None = None
    cell: Positive | None = None
    oriented: bool = False
    scale: Positive = 1.0


class ControllerSpec(_Table):
    law: Literal["gradient", "potential", "switching"] | None = None
    alpha: Positive | None = None
    alpha_heading: NonNegative | None = None
    beta: Positive | None = None
    gamma_pf: Positive | None = None
    gamma_d: Positive | None = None
    turn_gain: NonNegative | None = None
    gamma: NonNegative | None = None
    neighborhood: Positive | None = None


class AgentSpec(_Table):
    footprint: Name | None = None
    tasks: dict[str, Name] | None = None
    primary: Name | None = None
    weights: dict[str, NonNegative] | None = None
    positions: Points
    headings: Any = None  # a number or one per agent: checked when the group is built
    max_speed: Positive | None = None
    name: str = ""
    controller: ControllerSpec | None = None


class TargetSpec(_Table):
    footprint: Name
    positions: Points | None = None
    velocity: Point | None = None
    waypoints: Annotated[list[Waypoint], Field(min_length=1)] | None = None
    heading: Number = 0.0
    appear: Number | None = None
    vanish: Number | None = None


class RegionSpec(_Table):
    shape: Literal["disk", "polygon", "raster"]
    center: Point | None = None
    radius: Positive | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None
    file: Name | None = None
    bounds: Bounds | None = None
    level: NonNegative = 1.0
    appear: Number | None = None
    vanish: Number | None = None


class TaskSettings(_Table):
    name: Name = "task"
    weight: NonNegative = 1.0
    penalty_power: Annotated[float, Field(gt=1)] = 2.0
    sigma: Any = 1.0  # a number >= 0 or an image file: checked when the task is built


class TaskSpec(TaskSettings):
    name: Name
    targets: list[TargetSpec] = []
    regions: list[RegionSpec] = []


class SimulationSpec(_Table):
    dt: Positive = 0.05
    duration: NonNegative = 40.0
    stop_tolerance: NonNegative | None = None
    record_every: Annotated[int, Field(ge=1)] = 1


class ReassignSpec(_Table):
    agents: Annotated[list[Index], Field(min_length=1)]
    tasks: dict[str, Name] | None = None
    footprint: Name | None = None
    primary: Name | None = None


class EventSpec(_Table):
    time: Number
    lose: list[Index] = []
    add: AgentSpec | None = None
    reassign: ReassignSpec | None = None


class LossesSpec(_Table):
    rate: NonNegative
    seed: Index = 0
    start: NonNegative = 0.0


class ScenarioSpec(_Table):
    name: Name | None = None
    description: str = ""
    domain: DomainSpec
    footprints: dict[str, FootprintSpec]
    agents: Annotated[list[AgentSpec], Field(min_length=1)]
    targets: list[TargetSpec] | None = None
    regions: list[RegionSpec] | None = None
    task: TaskSettings | None = None
    tasks: Annotated[list[TaskSpec], Field(min_length=1)] | None = None
    controller: ControllerSpec = ControllerSpec()
    simulation: SimulationSpec = SimulationSpec()
    events: list[EventSpec] = []
    losses: LossesSpec | None = None


# keys that belong to each shape (beyond `shape`); the others are refused for that shape
_FOOTPRINT_KEYS = {
    "gaussian": ("amplitude", "sigma", "radius"),
    "disk": ("amplitude", "radius", "edge"),
    "raster": ("file", "cell", "oriented", "scale"),
}
_FOOTPRINT_REQUIRED = {"gaussian": ("sigma",), "disk": ("radius",), "raster": ("file", "cell")}
_REGION_KEYS = {
    "disk": ("center", "radius"),
    "polygon": ("vertices",),
    "raster": ("file", "bounds"),
}
_REGION_COMMON = ("level", "appear", "vanish")


# --------------------------------------------------------------------------- messages
def key_path(loc: Loc) -> str:
    """``('agents', 0, 'positions', 1)`` → ``agents[0].positions[1]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            name = part if re.fullmatch(r"[A-Za-z0-9_-]+", part) else f'"{part}"'
            out += f".{name}" if out else name
    return out


def _show(value: Any, limit: int = 60) -> str:
    """A value as the file would write it (true, 'abc', [1.0, 2.0]), shortened if long."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        s = "true" if value else "false"
    elif isinstance(value, str | int | float):
        s = repr(value)
    elif isinstance(value, list | tuple | np.ndarray):
        s = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, datetime.date | datetime.time):
        s = value.isoformat()  # TOML dates and times, as the file wrote them
    elif isinstance(value, Mapping):
        s = "{" + ", ".join(f"{k} = {_show(v, limit)}" for k, v in value.items()) + "}"
    else:
        s = repr(value)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _num(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _problem(err: Mapping[str, Any]) -> str:
    """A pydantic error as a short phrase in the file's terms."""
    kind, ctx = err["type"], err.get("ctx") or {}
    got = f" (got {_show(err.get('input'))})"
    simple = {
        "missing": "missing required key",
        "extra_forbidden": "unknown key",
    }
    typed = {
        "finite_number": "must be a finite number",
        "float_type": "expected a number",
        "float_parsing": "expected a number",
        "int_type": "expected an integer",
        "int_parsing": "expected an integer",
        "int_from_float": "expected an integer",
        "bool_type": "expected true or false",
        "string_type": "expected a string",
        "list_type": "expected a list",
        "tuple_type": "expected a list",
        "dict_type": "expected a table",
        "model_type": "expected a table",
        "model_attributes_type": "expected a table",
    }
    bounds = {
        "greater_than": ("gt", ">"),
        "greater_than_equal": ("ge", ">="),
        "less_than": ("lt", "<"),
        "less_than_equal": ("le", "<="),
    }
    if kind in simple:
        return simple[kind]
    if kind in typed:
        return typed[kind] + got
    if kind in bounds:
        key, op = bounds[kind]
        return f"must be {op} {_num(ctx[key])}{got}"
    if kind == "too_short":
        if ctx.get("min_length") == 1:
            return "must not be empty"
        return f"needs at least {ctx['min_length']} items (got {ctx['actual_length']})"
    if kind == "too_long":
        return f"takes at most {ctx['max_length']} items (got {ctx['actual_length']})"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "literal_error":
        return f"must be {ctx['expected']}{got}"
    if kind == "length":
        return f"expected {ctx['what']}{got}"
    msg = str(err.get("msg", kind))
    return msg[:1].lower() + msg[1:] + got


# --------------------------------------------------------------------------- entry points
def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped with dfswarm (stems of ``scenarios/*.toml``)."""
    folder = resources.files("dfswarm").joinpath("scenarios")
    if not folder.is_dir():
        return []
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def bundled_path(name: str) -> Path:
    """Path of the bundled scenario ``name``; ScenarioError if there is none of that name."""
    if name in bundled_scenarios():
        return Path(str(resources.files("dfswarm").joinpath("scenarios", f"{name}.toml")))
    raise ScenarioError("", "", _not_found(name))


def _not_found(source: str) -> str:
    names = bundled_scenarios()
    return (
        f"no such scenario file or bundled scenario: {source!r} "
        f"(bundled: {', '.join(names) if names else 'none'})"
    )


def load_scenario(source: str | os.PathLike) -> Scenario:
    """Load a scenario from a TOML file or by the name of a bundled scenario.

    Relative file names inside the file (raster footprints and regions, σ images) are read
    relative to the scenario file. Raises :class:`ScenarioError` for any bad input.
    """
    path = Path(source)
    label = str(source)
    if not path.is_file():
        if isinstance(source, str) and source in bundled_scenarios():
            path = bundled_path(source)
            label = str(path)
        elif path.exists():
            raise ScenarioError(label, "", "not a file")
        else:
            raise ScenarioError("", "", _not_found(str(source)))
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(label, exc) from None
    except UnicodeDecodeError:
        raise ScenarioError(label, "", "not a UTF-8 text file") from None
    except OSError as exc:
        raise ScenarioError(label, "", f"cannot read the file ({exc.strerror or exc})") from None
    return scenario_from_dict(data, source=label, base_dir=path.resolve().parent)


validate = load_scenario


def _toml_error(label: str, exc: tomllib.TOMLDecodeError) -> ScenarioError:
    msg = str(exc)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
    if m:
        where = f"line {m.group(1)}, column {m.group(2)}"
        msg = msg[: m.start()]
    else:
        m = re.search(r"\s*\(at end of document\)\s*$", msg)
        where = "end of file" if m else ""
        msg = msg[: m.start()] if m else msg
    return ScenarioError(label, where, f"invalid TOML ({msg})")


def scenario_from_dict(
    data: Mapping[str, Any],
    source: str = "<dict>",
    base_dir: str | os.PathLike | None = None,
) -> Scenario:
    """Validate a parsed TOML document (a dict) and build its :class:`Scenario`.

    ``source`` names the file in error messages and becomes ``Scenario.source``; relative file
    names are resolved against ``base_dir`` (default: the current directory).
    """
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        raise ScenarioError(source, key_path(tuple(err["loc"])), _problem(err)) from None
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    try:
        return _Builder(spec, source, base).build()
    except _Invalid as exc:
        raise ScenarioError(source, key_path(exc.loc), exc.problem) from None
    except ValueError as exc:  # a constructor's own check that the schema did not foresee
        raise ScenarioError(source, "", str(exc)) from None


# --------------------------------------------------------------------------- building
def _given(model: BaseModel) -> list[str]:
    """Keys the file set on ``model``, in schema order."""
    return [k for k in type(model).model_fields if k in model.model_fields_set]


class _Builder:
    """Builds the Scenario objects from a validated spec, checking what types cannot."""

    def __init__(self, spec: ScenarioSpec, source: str, base: Path) -> None:
        self.spec, self.source, self.base = spec, source, base

    # ---------------------------------------------------------------- top level
    def build(self) -> Scenario:
        s = self.spec
        self.grid = self._grid()
        self.footprints = {n: self._footprint(n, f) for n, f in s.footprints.items()}
        self.tasks = self._tasks()
        self.task_names = [t.name for t in self.tasks]
        self.served: set[str] = set()
        law = self._law(s.controller, None, ("controller",))
        groups = [self._group(g, ("agents", i)) for i, g in enumerate(s.agents)]
        events = self._events(sum(len(g) for g in groups))
        for k, name in enumerate(self.task_names):
            if name not in self.served:
                loc: Loc = ("tasks", k) if s.tasks is not None else ("agents",)
                raise _Invalid(loc, f"no agent group serves task {name!r}")
        sim = s.simulation
        if sim.dt * MAX_STEPS < sim.duration:
            raise _Invalid(
                ("simulation", "dt"),
                f"the run would take {sim.duration / sim.dt:.3g} steps (at most {MAX_STEPS:,})",
            )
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
                name=name or "scenario",
                footprints=self.footprints,
                source=self.source,
                notes=s.description,
                record_every=sim.record_every,
            )
        except ValueError as exc:
            raise _Invalid((), str(exc)) from None
        return sc

    def _grid(self) -> Grid:
        d = self.spec.domain
        for axis, (lo, hi) in zip("xy", d.bounds, strict=True):
            if not lo < hi:
                raise _Invalid(
                    ("domain", "bounds"),
                    f"{axis}min must be < {axis}max (got {_show(d.bounds)})",
                )
        size = min(hi - lo for lo, hi in d.bounds)
        if d.spacing > size:
            raise _Invalid(
                ("domain", "spacing"), f"must not exceed the box size {size:g} (got {d.spacing!r})"
            )
        cells = np.prod([round((hi - lo) / d.spacing) for lo, hi in d.bounds])
        if cells > MAX_CELLS:
            raise _Invalid(
                ("domain", "spacing"),
                f"too fine: {cells:.3g} cells (at most {MAX_CELLS:,}) (got {d.spacing!r})",
            )
        return Grid(((d.bounds[0][0], d.bounds[0][1]), (d.bounds[1][0], d.bounds[1][1])), d.spacing)

    def _inside(self, points: Sequence[Sequence[float]], loc: Loc) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        ok = self.grid.contains(p)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            b = [list(r) for r in self.grid.bounds]
            raise _Invalid(
                (*loc, i), f"outside the domain {_show(b, 200)} (got {_show(list(p[i]))})"
            )
        return p

    def _path(self, name: str, loc: Loc) -> Path:
        p = Path(name).expanduser()
        p = p if p.is_absolute() else self.base / p
        if not p.is_file():
            raise _Invalid(loc, f"file not found: {p}")
        return p

    def _image(self, name: str, loc: Loc) -> np.ndarray:
        """A raster for a region or σ: 2-D, finite, >= 0."""
        path = self._path(name, loc)
        try:
            img = load_raster(path)
        except ValueError as exc:
            raise _Invalid(loc, str(exc)) from None
        if img.size == 0 or not np.isfinite(img).all() or (img < 0).any():
            raise _Invalid(loc, f"raster {path} must be non-empty with finite values >= 0")
        return img

    # ---------------------------------------------------------------- footprints
    def _footprint(self, name: str, f: FootprintSpec) -> Footprint:
        loc: Loc = ("footprints", name)
        allowed = _FOOTPRINT_KEYS[f.shape]
        for key in _given(f):
            if key != "shape" and key not in allowed:
                raise _Invalid(
                    (*loc, key),
                    f"unknown key for a {f.shape!r} footprint (keys: {', '.join(allowed)})",
                )
        for key in _FOOTPRINT_REQUIRED[f.shape]:
            if getattr(f, key) is None:
                raise _Invalid((*loc, key), f"missing required key (for a {f.shape!r} footprint)")
        try:
            if f.shape == "gaussian":
                return GaussianFootprint(f.amplitude, f.sigma, f.radius)
            if f.shape == "disk":
                return DiskFootprint(f.amplitude, f.radius, f.edge)
        except ValueError as exc:
            raise _Invalid(loc, str(exc)) from None
        path = self._path(f.file, (*loc, "file"))
        try:
            values = load_raster(path)
            return RasterFootprint(values * f.scale, f.cell, f.oriented, source=str(path))
        except ValueError as exc:
            raise _Invalid((*loc, "file"), str(exc)) from None

    def _named_footprint(self, name: str, loc: Loc) -> Footprint:
        if name not in self.footprints:
            known = ", ".join(sorted(self.footprints)) or "none defined"
            raise _Invalid(loc, f"unknown footprint {name!r} (known: {known})")
        return self.footprints[name]

    # ---------------------------------------------------------------- tasks
    def _tasks(self) -> list[Task]:
        s = self.spec
        if s.tasks is None:
            settings = s.task or TaskSettings()
            targets, regions = s.targets or [], s.regions or []
            if not targets and not regions:
                raise _Invalid(
                    ("targets",),
                    "the task needs at least one [[targets]] or [[regions]] table (none given)",
                )
            return [self._task(settings, targets, regions, ("task",), (), ())]
        for key in ("targets", "regions", "task"):
            if getattr(s, key) is not None:
                raise _Invalid(
                    (key,),
                    "cannot be combined with [[tasks]] (put it inside each [[tasks]] table)",
                )
        seen: dict[str, int] = {}
        tasks = []
        for k, t in enumerate(s.tasks):
            loc: Loc = ("tasks", k)
            if t.name in seen:
                raise _Invalid(
                    (*loc, "name"), f"duplicate task name {t.name!r} (tasks[{seen[t.name]}])"
                )
            seen[t.name] = k
            if not t.targets and not t.regions:
                raise _Invalid(loc, f"task {t.name!r} needs at least one target or region")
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
            raise _Invalid(loc, str(exc)) from None

    def _sigma(self, value: Any, loc: Loc) -> float | np.ndarray:
        if isinstance(value, str) and value:
            img = self._image(value, loc)
            return RasterRegion(img, 1.0).values(self.grid)
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise _Invalid(
                loc, f"expected a number >= 0 or an image file name (got {_show(value)})"
            )
        if not math.isfinite(value):
            raise _Invalid(loc, f"must be a finite number (got {_show(value)})")
        if value < 0:
            raise _Invalid(loc, f"must be >= 0 (got {_show(value)})")
        return float(value)

    def _schedule(self, spec: TargetSpec | RegionSpec, loc: Loc) -> Schedule:
        appear = -math.inf if spec.appear is None else spec.appear
        vanish = math.inf if spec.vanish is None else spec.vanish
        if not vanish > appear:
            raise _Invalid((*loc, "vanish"), f"must be > appear ({appear!r}) (got {vanish!r})")
        return Schedule(appear, vanish)

    def _targets(self, t: TargetSpec, loc: Loc) -> list[Target]:
        fp = self._named_footprint(t.footprint, (*loc, "footprint"))
        sched = self._schedule(t, loc)
        if t.waypoints is not None:
            for key in ("positions", "velocity"):
                if getattr(t, key) is not None:
                    raise _Invalid(
                        (*loc, key), "cannot be combined with waypoints (they set the path)"
                    )
            w = np.asarray(t.waypoints, dtype=float)
            self._inside(w[:, 1:], (*loc, "waypoints"))
            bad = np.flatnonzero(np.diff(w[:, 0]) <= 0)
            if len(bad):
                i = int(bad[0]) + 1
                t1, t0 = float(w[i, 0]), float(w[i - 1, 0])
                raise _Invalid(
                    (*loc, "waypoints", i), f"times must increase (got t = {t1!r} after {t0!r})"
                )
            return [Target(fp, tuple(w[0, 1:]), waypoints=w, heading=t.heading, schedule=sched)]
        if t.positions is None:
            raise _Invalid((*loc, "positions"), "missing required key (or give waypoints)")
        pts = self._inside(t.positions, (*loc, "positions"))
        vel = (0.0, 0.0) if t.velocity is None else (t.velocity[0], t.velocity[1])
        return [
            Target(fp, (float(x), float(y)), vel, heading=t.heading, schedule=sched) for x, y in pts
        ]

    def _region(self, r: RegionSpec, loc: Loc):
        allowed = _REGION_KEYS[r.shape]
        for key in _given(r):
            if key != "shape" and key not in allowed and key not in _REGION_COMMON:
                keys = ", ".join((*allowed, *_REGION_COMMON))
                raise _Invalid((*loc, key), f"unknown key for a {r.shape!r} region (keys: {keys})")
        required = {"disk": ("center", "radius"), "polygon": ("vertices",), "raster": ("file",)}
        for key in required[r.shape]:
            if getattr(r, key) is None:
                raise _Invalid((*loc, key), f"missing required key (for a {r.shape!r} region)")
        sched = self._schedule(r, loc)
        if r.shape == "disk":
            return DiskRegion((r.center[0], r.center[1]), r.radius, r.level, sched)
        if r.shape == "polygon":
            return PolygonRegion(np.asarray(r.vertices, dtype=float), r.level, sched)
        bounds = None
        if r.bounds is not None:
            (x0, x1), (y0, y1) = r.bounds
            if not (x0 < x1 and y0 < y1):
                raise _Invalid((*loc, "bounds"), f"min must be < max (got {_show(r.bounds)})")
            bounds = ((x0, x1), (y0, y1))
        img = self._image(r.file, (*loc, "file"))
        return RasterRegion(img, r.level, bounds, sched)

    # ---------------------------------------------------------------- agents and laws
    def _law(self, c: ControllerSpec, top: ControllerSpec | None, loc: Loc) -> Law:
        gains = {k: getattr(c, k) for k in type(c).model_fields if k != "law"}
        name = c.law
        if top is not None:  # a group's own gains, falling back to the mission's
            gains = {k: v if v is not None else getattr(top, k) for k, v in gains.items()}
            name = name or top.law
        try:
            return make_law(name or "switching", **gains)
        except ValueError as exc:
            raise _Invalid(loc, str(exc)) from None

    def _taskmap(
        self, footprint: str | None, tasks: Mapping[str, str] | None, loc: Loc
    ) -> dict[str, Footprint]:
        """Task name → DF, from either ``footprint`` (one task) or ``tasks``."""
        if footprint is not None and tasks is not None:
            raise _Invalid((*loc, "footprint"), "give either footprint or tasks, not both")
        if footprint is not None:
            if len(self.task_names) > 1:
                raise _Invalid(
                    (*loc, "footprint"),
                    f"this file has {len(self.task_names)} tasks: give "
                    "tasks = {task name = footprint name} instead",
                )
            return {self.task_names[0]: self._named_footprint(footprint, (*loc, "footprint"))}
        if tasks is None:
            raise _Invalid(
                (*loc, "footprint"), "missing required key (or tasks = {task = footprint})"
            )
        if not tasks:
            raise _Invalid((*loc, "tasks"), "must not be empty")
        out = {}
        for task, fp in tasks.items():
            if task not in self.task_names:
                known = ", ".join(self.task_names)
                raise _Invalid((*loc, "tasks", task), f"unknown task {task!r} (known: {known})")
            out[task] = self._named_footprint(fp, (*loc, "tasks", task))
        return out

    def _primary(self, primary: str | None, taskmap: Mapping[str, Footprint], loc: Loc) -> None:
        if primary is not None and primary not in taskmap:
            raise _Invalid(
                (*loc, "primary"),
                f"{primary!r} is not one of this group's tasks ({', '.join(taskmap)})",
            )

    def _group(self, g: AgentSpec, loc: Loc) -> AgentGroup:
        taskmap = self._taskmap(g.footprint, g.tasks, loc)
        self.served.update(taskmap)
        self._primary(g.primary, taskmap, loc)
        for task in g.weights or {}:
            if task not in taskmap:
                raise _Invalid(
                    (*loc, "weights", task),
                    f"{task!r} is not one of this group's tasks ({', '.join(taskmap)})",
                )
        pos = self._inside(g.positions, (*loc, "positions"))
        headings = self._headings(g.headings, len(pos), (*loc, "headings"))
        law = None
        if g.controller is not None:
            law = self._law(g.controller, self.spec.controller, (*loc, "controller"))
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
            )
        except ValueError as exc:
            raise _Invalid(loc, str(exc)) from None

    def _headings(self, value: Any, n: int, loc: Loc) -> np.ndarray | None:
        if value is None:
            return None
        values = value if isinstance(value, list) else [value]
        for i, v in enumerate(values):
            where = (*loc, i) if isinstance(value, list) else loc
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise _Invalid(where, f"expected a number (got {_show(v)})")
            if not math.isfinite(v):
                raise _Invalid(where, f"must be a finite number (got {_show(v)})")
        if isinstance(value, list) and len(values) != n:
            raise _Invalid(
                loc, f"expected one number or {n} (one per agent) (got {len(values)} numbers)"
            )
        return np.asarray(values, dtype=float)

    # ---------------------------------------------------------------- events
    def _events(self, n_initial: int) -> list[Event]:
        specs = self.spec.events
        duration = self.spec.simulation.duration
        for i, e in enumerate(specs):
            if not 0.0 <= e.time <= duration:
                raise _Invalid(
                    ("events", i, "time"),
                    f"must lie within the run [0, {duration:g}] (got {e.time!r})",
                )
            if not e.lose and e.add is None and e.reassign is None:
                raise _Invalid(("events", i), "needs at least one of lose, add or reassign")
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
            raise _Invalid(loc, f"no agent {a} (the mission has {n} agents, numbered 0 to {n - 1})")
        r = joined[a]
        # within one event, losses act before additions and additions before reassignments
        if r > rank or (r == rank and not same):
            j = order[r]
            raise _Invalid(
                loc,
                f"agent {a} only joins at t = {specs[j].time:g} (events[{j}].add), "
                f"not before this event",
            )
        if a in lost:
            j = lost[a]
            raise _Invalid(loc, f"agent {a} is already lost at t = {specs[j].time:g} (events[{j}])")


__all__ = [
    "ScenarioError",
    "ScenarioSpec",
    "bundled_path",
    "bundled_scenarios",
    "key_path",
    "load_scenario",
    "scenario_from_dict",
    "validate",
]
