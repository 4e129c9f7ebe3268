"""A :class:`Scenario` as a scenario file: the inverse of the builder (:mod:`.build`).

:func:`scenario_files` gives the TOML text and the data files it names; loading them back
(:func:`dfswarm.load_scenario`) gives a scenario equal to the one dumped, field by field and
array by array, whether it was loaded from a file or built in Python::

    files = scenario_files(sc, "mission")  # {"mission.toml": ..., "mission.region-0-0.npy": ...}
    save_scenario(sc, "out/mission.toml")  # the same files, written beside each other

Raster data (raster footprints and regions, σ images) is written as ``.npy`` files beside the
TOML, never referenced by the path it came from: the saved mission is then self-contained (it
can be moved, zipped or sent), float64 survives exactly (a PNG holds 8 or 16 bits), and arrays
built in Python, which have no file, are written the same way. Arrays in the TOML are compact
(one row per line). What a file cannot say is refused with one line (a user-defined footprint,
region, law or vehicle class; a σ given as a function; a group law whose unset gains the
mission's ``[controller]`` would fill).
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import re
import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.altitude import CameraFootprint, ScaledFootprint
from ..core.footprints import DiskFootprint, Footprint, GaussianFootprint, RasterFootprint
from ..core.tasks import DiskRegion, HingePenalty, PolygonRegion, RasterRegion, Schedule, Task
from ..core.zones import DiskZone, PolygonZone
from ..sim.dynamics import VEHICLES, make_vehicle
from ..sim.laws import LAWS, make_law
from ..sim.scenario import AgentGroup, Scenario
from .toml_writer import Inline, dumps

_SAFE = re.compile(r"[A-Za-z0-9_-]+")


class DumpError(ValueError):
    """A scenario that a scenario file cannot express (one line saying what)."""


def scenario_files(sc: Scenario, stem: str = "mission", header: str = "") -> dict[str, bytes]:
    """``{file name: content}``: ``<stem>.toml`` first, then the ``.npy`` files it names."""
    doc, arrays = scenario_document(sc, stem)
    text = dumps(doc, header)
    if tomllib.loads(text) != _plain(doc):  # the writer's own promise, checked every time
        raise AssertionError("the TOML writer did not reproduce the document")
    files = {f"{stem}.toml": text.encode()}
    for name, arr in arrays.items():
        buf = io.BytesIO()
        np.save(buf, np.asarray(arr, dtype=float), allow_pickle=False)
        files[name] = buf.getvalue()
    return files


def save_scenario(sc: Scenario, path: str | os.PathLike, header: str = "") -> Path:
    """Write ``sc`` to ``path`` (a ``.toml``) and its data files beside it; returns the path.

    The files are loaded back before any is written (a scenario the loader would refuse
    raises its :class:`ScenarioError`), then each appears atomically, the TOML last.
    """
    from .load import scenario_from_dict

    path = Path(path)
    if path.suffix != ".toml":
        raise DumpError(f"{path}: a scenario file's name must end in .toml")
    files = scenario_files(sc, path.stem, header)
    with tempfile.TemporaryDirectory() as d:
        for name, data in files.items():
            (Path(d) / name).write_bytes(data)
        doc = tomllib.loads(files[path.name].decode())
        scenario_from_dict(doc, source=str(path), base_dir=d)
    path.parent.mkdir(parents=True, exist_ok=True)
    for name in sorted(files, key=lambda n: n == path.name):  # the TOML last
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(files[name])
            os.replace(tmp, path.parent / name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return path


def scenario_document(sc: Scenario, stem: str = "mission") -> tuple[dict, dict[str, np.ndarray]]:
    """The TOML document of ``sc`` (as :func:`tomllib.loads` would read it, with
    :class:`Inline` marking inline tables) and the arrays of the data files it names."""
    return _Dump(sc, stem).document()


def _plain(doc: Any) -> Any:
    if isinstance(doc, Mapping):
        return {k: _plain(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_plain(v) for v in doc]
    return doc


# --------------------------------------------------------------------------- values
def _num(x: Any) -> float | int:
    if isinstance(x, bool | np.bool_):
        raise DumpError(f"expected a number (got {x!r})")
    if isinstance(x, int | np.integer):
        return int(x)
    return float(x)


def _value(x: Any) -> Any:
    """A law's or vehicle's field as TOML reads it (numbers and strings)."""
    return x if isinstance(x, str) else _num(x)


def _rows(a: Any) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(a, dtype=float)]


def _point(p: Any) -> list[float]:
    return [float(v) for v in p]


def _schedule(s: Schedule, out: dict[str, Any]) -> dict[str, Any]:
    if math.isfinite(s.appear):
        out["appear"] = float(s.appear)
    if math.isfinite(s.vanish):
        out["vanish"] = float(s.vanish)
    return out


def _aerial_footprint(fp: CameraFootprint | ScaledFootprint, planar) -> dict[str, Any]:
    """The table of an altitude-dependent footprint (``planar``: a planar base's table)."""
    if isinstance(fp, CameraFootprint):
        d: dict[str, Any] = {"shape": "camera", "fov_deg": _num(fp.fov_deg)}
        if fp.view != "round":
            d["view"] = fp.view
        if fp.amplitude != 1.0:
            d["amplitude"] = _num(fp.amplitude)
        if fp.edge is not None:
            d["edge"] = _num(fp.edge)
    else:
        d = {**planar(fp.base), "scale_with_altitude": True}
    q = fp.quality
    if q.model == "table":
        d["quality_table"] = [[_num(z), _num(m)] for z, m in q.table]
    elif q.model != "inverse_square":
        d["quality"] = q.model
    if fp.ref_altitude != 1.0:
        d["ref_altitude"] = _num(fp.ref_altitude)
    return d


def _altitude_keys(g: AgentGroup, vehicle: dict[str, Any]) -> dict[str, Any]:
    """A group's ``altitudes`` and ``altitude_gain``; its vertical limits go into ``vehicle``."""
    z = np.asarray(g.altitudes, dtype=float)
    d: dict[str, Any] = {"altitudes": float(z[0]) if (z == z[0]).all() else [float(v) for v in z]}
    if g.altitude_gain is not None:
        d["altitude_gain"] = _num(g.altitude_gain)
    lim = g.altitude_limits
    if lim is not None:
        for f in dataclasses.fields(lim):
            v = getattr(lim, f.name)
            if v is not None and v != f.default:
                vehicle[f.name] = _num(v)
    return d


def law_keys(law: Any) -> dict[str, Any]:
    """``[controller]`` keys of a built-in law: ``law`` and every gain it holds (sub-laws'
    gains too, flat), read from its dataclass fields."""
    name = getattr(law, "name", None)
    if not isinstance(name, str) or name not in LAWS or not dataclasses.is_dataclass(law):
        raise DumpError(f"a {type(law).__name__} law cannot be written to a scenario file")
    out: dict[str, Any] = {"law": name}

    def walk(obj: Any) -> None:
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                walk(v)
            elif v is not None:
                out[f.name] = _value(v)

    walk(law)
    if make_law(name, **{k: v for k, v in out.items() if k != "law"}) != law:  # a subclass
        raise DumpError(f"a {type(law).__name__} law cannot be written to a scenario file")
    return out


# --------------------------------------------------------------------------- the document
def _group_exports(sc: Scenario) -> dict[int, dict[str, Any]]:
    """Each group's ``[agents.export]`` table (by ``id`` of the group), from the per-agent
    settings a georeferenced mission keeps in ``Scenario.geo["agents"]`` (the file's groups,
    then the groups events add, in time order)."""
    per_agent = (sc.geo or {}).get("agents")
    if not per_agent:
        return {}
    groups = list(sc.agents) + [e.add for e in sc.events if e.add is not None]
    out: dict[int, dict[str, Any]] = {}
    first = 0
    for g in groups:
        table = {k: v[first] for k, v in per_agent.items() if v[first] is not None}
        out[id(g)] = {k: v if isinstance(v, str) else _num(v) for k, v in table.items()}
        first += len(g)
    return out


class _Dump:
    def __init__(self, sc: Scenario, stem: str) -> None:
        self.sc, self.stem = sc, stem
        self.arrays: dict[str, np.ndarray] = {}
        self.footprints: dict[str, dict[str, Any]] = {}
        self.named: list[tuple[str, Footprint]] = []
        for name, fp in sc.footprints.items():
            self._add_footprint(name, fp)
        self.single = len(sc.tasks) == 1
        self.task0 = sc.tasks[0].name
        # the law's gains, and those the file gave other laws (`dfswarm compare` runs them)
        own = law_keys(sc.law)  # refuses a law a file cannot name
        others = {k: _value(v) for k, v in sc.controller.items() if v is not None}
        self.top = {"law": own["law"], **others, **own}

    # ------------------------------------------------------------ footprints
    def _add_footprint(self, name: str, fp: Footprint) -> str:
        self.named.append((name, fp))
        self.footprints[name] = self._footprint(name, fp)
        return name

    def fp_name(self, fp: Footprint) -> str:
        """The name of ``fp`` (the scenario's own, else a new one)."""
        for name, known in self.named:
            if known is fp:
                return name
        for name, known in self.named:  # an equal footprint (frozen dataclasses)
            if type(known) is type(fp) and not isinstance(fp, RasterFootprint) and known == fp:
                return name
        i = len(self.named)
        while f"footprint{i}" in self.footprints:
            i += 1
        return self._add_footprint(f"footprint{i}", fp)

    def _file(self, kind: str, label: str) -> str:
        label = label if _SAFE.fullmatch(label) else str(len(self.arrays))
        return f"{self.stem}.{kind}-{label}.npy"

    def _footprint(self, name: str, fp: Footprint) -> dict[str, Any]:
        if type(fp) is GaussianFootprint:
            d: dict[str, Any] = {"shape": "gaussian", "amplitude": _num(fp.amplitude),
                                 "sigma": _num(fp.sigma)}  # fmt: skip
            if fp.radius is not None:
                d["radius"] = _num(fp.radius)
            return d
        if type(fp) is DiskFootprint:
            d = {"shape": "disk", "amplitude": _num(fp.amplitude), "radius": _num(fp.radius)}
            if fp.edge is not None:
                d["edge"] = _num(fp.edge)
            return d
        if type(fp) is RasterFootprint:
            file = self._file("footprint", name)
            self.arrays[file] = fp.values.T[::-1]  # field layout [ix, iy] back to the picture
            return {"shape": "raster", "file": file, "cell": _num(fp.cell),
                    "oriented": bool(fp.oriented)}  # fmt: skip
        if isinstance(fp, CameraFootprint | ScaledFootprint):
            return _aerial_footprint(fp, lambda base: self._footprint(name, base))
        raise DumpError(f"a {type(fp).__name__} footprint cannot be written to a scenario file")

    # ------------------------------------------------------------ top level
    def document(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        sc = self.sc
        (x0, x1), (y0, y1) = sc.grid.bounds
        doc: dict[str, Any] = {"name": sc.name}
        if sc.notes:
            doc["description"] = sc.notes
        doc["domain"] = {"bounds": [[x0, x1], [y0, y1]], "spacing": _num(sc.grid.spacing)}
        geo = sc.geo or {}
        if geo.get("origin") is not None:  # a local tangent plane: bounds in metres E/N of it
            doc["domain"]["origin"] = [float(v) for v in geo["origin"]]
        elif geo.get("crs") is not None:  # every point is written in the CRS's metres
            doc["domain"]["crs"] = str(geo["crs"])
        if getattr(sc, "terrain", None) is not None:  # on the grid, as the file gives it
            file = self._file("terrain", "ground")
            self.arrays[file] = sc.terrain.image()
            doc["domain"]["terrain"] = file
        self._exports = _group_exports(sc)
        doc["footprints"] = self.footprints  # filled as groups and targets name theirs
        tasks = [self._task(k, t) for k, t in enumerate(sc.tasks)]
        if self.single:
            task = tasks[0]
            settings = {k: task.pop(k) for k in ("name", "weight", "penalty_power", "sigma")
                        if k in task}  # fmt: skip
            if settings != {"name": "task"}:
                doc["task"] = settings
            doc.update(task)
        else:
            doc["tasks"] = tasks
        doc["agents"] = [self._group(g) for g in sc.agents]
        doc["controller"] = self.top
        sim: dict[str, Any] = {"dt": _num(sc.dt), "duration": _num(sc.duration)}
        if sc.stop_tolerance is not None:
            sim["stop_tolerance"] = _num(sc.stop_tolerance)
        if sc.record_every != 1:
            sim["record_every"] = int(sc.record_every)
        doc["simulation"] = sim
        if sc.events:
            doc["events"] = [self._event(e) for e in sc.events]
        if sc.random_losses is not None:
            rl = sc.random_losses
            doc["losses"] = {"rate": _num(rl.rate), "seed": int(rl.seed), "start": _num(rl.start)}
        if sc.communication is not None:
            doc["communication"] = self._communication(sc.communication)
        if sc.safety is not None:
            self._safety(sc.safety, doc)
        return doc, self.arrays

    def _communication(self, c: Any) -> dict[str, Any]:
        d: dict[str, Any] = {"knowledge": c.knowledge}
        if math.isfinite(c.range):
            d["range"] = _num(c.range)
        d.update(loss=_num(c.loss), delay=int(c.delay), period=int(c.period))
        if math.isfinite(c.max_age):
            d["max_age"] = _num(c.max_age)
        d["seed"] = int(c.seed)
        if c.accuracy > 0:
            d["accuracy"] = _num(c.accuracy)
        return d

    def _safety(self, s: Any, doc: dict[str, Any]) -> None:
        d: dict[str, Any] = {}
        if s.min_separation is not None:
            d["min_separation"] = _num(s.min_separation)
        if getattr(s, "vertical_separation", None) is not None:
            d["vertical_separation"] = _num(s.vertical_separation)
        doc["safety"] = {**d, "decay": _num(s.decay), "hold_time": _num(s.hold_time)}
        obstacles: list[dict[str, Any]] = []
        for z in s.zones:
            if type(z) is DiskZone:
                obstacles.append({"shape": "disk", "center": _point(z.center),
                                  "radius": _num(z.radius)})  # fmt: skip
            elif type(z) is PolygonZone:
                obstacles.append({"shape": "polygon", "vertices": _rows(z.vertices)})
            else:
                raise DumpError(f"a {type(z).__name__} zone cannot be written to a scenario file")
        if obstacles:
            doc["obstacles"] = obstacles

    # ------------------------------------------------------------ tasks
    def _task(self, k: int, task: Task) -> dict[str, Any]:
        d: dict[str, Any] = {"name": task.name}
        if task.weight != 1.0:
            d["weight"] = _num(task.weight)
        if type(task.penalty) is not HingePenalty:
            raise DumpError(f"task {task.name!r}: a {type(task.penalty).__name__} penalty "
                            "cannot be written to a scenario file")  # fmt: skip
        if task.penalty.power != 2.0:
            d["penalty_power"] = _num(task.penalty.power)
        sigma = task.sigma
        if isinstance(sigma, np.ndarray):
            if sigma.shape != self.sc.grid.shape:
                raise DumpError(f"task {task.name!r}: a sigma array must have the grid's shape "
                                f"{self.sc.grid.shape} (got {sigma.shape})")  # fmt: skip
            file = self._file("sigma", str(k))
            self.arrays[file] = sigma.T[::-1]  # field [ix, iy] to image rows from the top
            d["sigma"] = file
        elif callable(sigma):
            raise DumpError(f"task {task.name!r}: a sigma given as a function cannot be "
                            "written to a scenario file")  # fmt: skip
        elif float(sigma) != 1.0:
            d["sigma"] = float(sigma)
        targets = self._targets(task)
        regions = [self._region(r, f"{k}-{j}") for j, r in enumerate(task.regions)]
        if targets:
            d["targets"] = targets
        if regions:
            d["regions"] = regions
        return d

    def _targets(self, task: Task) -> list[dict[str, Any]]:
        """One table per run of plain targets that share footprint, velocity, heading and
        schedule (as the files are written); one per waypoint target."""
        out: list[dict[str, Any]] = []
        last: tuple | None = None
        for tg in task.targets:
            name = self.fp_name(tg.footprint)
            d: dict[str, Any] = {"footprint": name}
            if tg.waypoints is not None:
                d["waypoints"] = _rows(tg.waypoints)
            else:
                d["positions"] = [_point(tg.position)]
                if any(v != 0 for v in tg.velocity):
                    d["velocity"] = _point(tg.velocity)
            if tg.heading != 0:
                d["heading"] = float(tg.heading)
            _schedule(tg.schedule, d)
            key = None
            if tg.waypoints is None:
                key = (name, tuple(map(float, tg.velocity)), float(tg.heading), tg.schedule)
            if key is not None and key == last:
                out[-1]["positions"] += d["positions"]
            else:
                out.append(d)
            last = key
        return out

    def _region(self, r: Any, label: str) -> dict[str, Any]:
        d: dict[str, Any]
        if type(r) is DiskRegion:
            d = {"shape": "disk", "center": _point(r.center), "radius": _num(r.radius)}
        elif type(r) is PolygonRegion:
            d = {"shape": "polygon", "vertices": _rows(r.vertices)}
        elif type(r) is RasterRegion:
            file = self._file("region", label)
            self.arrays[file] = np.asarray(r.image, dtype=float)
            d = {"shape": "raster", "file": file}
            if r.bounds is not None:
                d["bounds"] = [_point(r.bounds[0]), _point(r.bounds[1])]
        else:
            raise DumpError(f"a {type(r).__name__} region cannot be written to a scenario file")
        if r.level != 1.0:
            d["level"] = _num(r.level)
        return _schedule(r.schedule, d)

    # ------------------------------------------------------------ agents
    def _taskmap(self, taskmap: Mapping[str, Footprint]) -> dict[str, Any]:
        if self.single and list(taskmap) == [self.task0]:
            return {"footprint": self.fp_name(taskmap[self.task0])}
        return {"tasks": Inline({t: self.fp_name(fp) for t, fp in taskmap.items()})}

    def _group(self, g: AgentGroup) -> dict[str, Any]:
        d: dict[str, Any] = {}
        if g.name:
            d["name"] = g.name
        d.update(self._taskmap(g.task_footprints(self.task0)))
        if g.primary is not None:
            d["primary"] = g.primary
        if g.weights is not None:
            d["weights"] = Inline({t: float(w) for t, w in g.weights.items()})
        d["positions"] = _rows(g.positions)
        h = np.asarray(g.headings, dtype=float)
        if h.any():
            d["headings"] = float(h[0]) if (h == h[0]).all() else [float(v) for v in h]
        if g.max_speed is not None:
            d["max_speed"] = _num(g.max_speed)
        if g.law is not None:
            d["controller"] = self._group_law(g.law)
        if g.vehicle is not None:
            d["vehicle"] = self._vehicle(g)
        if g.altitudes is not None:
            d.update(_altitude_keys(g, d.setdefault("vehicle", {})))
            if not d["vehicle"]:
                del d["vehicle"]
        export = self._exports.get(id(g))
        if export:
            d["export"] = export
        return d

    def _group_law(self, law: Any) -> dict[str, Any]:
        keys = law_keys(law)
        # the loader fills a group's unset gains from [controller]: that must give this law
        merged = {**{k: v for k, v in self.top.items() if k != "law"}, **keys}
        if make_law(keys["law"], **{k: v for k, v in merged.items() if k != "law"}) != law:
            raise DumpError(f"a group's {law.name} law leaves gains unset that [controller] "
                            "would set: it cannot be written to a scenario file")  # fmt: skip
        # only what differs from [controller]: the loader fills the rest from it
        return {k: v for k, v in keys.items() if k == "law" or self.top.get(k) != v}

    def _vehicle(self, g: AgentGroup) -> dict[str, Any]:
        v = g.vehicle
        model = getattr(v, "name", None)
        if not isinstance(model, str) or model not in VEHICLES or not dataclasses.is_dataclass(v):
            raise DumpError(f"a {type(v).__name__} vehicle cannot be written to a scenario file")
        limits = {f.name: _num(getattr(v, f.name)) for f in dataclasses.fields(v)
                  if getattr(v, f.name) is not None}  # fmt: skip
        if g.max_speed is not None:  # the group's max_speed is the vehicle's (the loader's rule)
            limits.pop("max_speed", None)
        full = {**limits, "max_speed": g.max_speed} if g.max_speed is not None else limits
        if make_vehicle(model, **full) != v:
            raise DumpError(f"a {model} vehicle whose max_speed differs from its group's "
                            "cannot be written to a scenario file")  # fmt: skip
        return {"model": model, **limits}

    # ------------------------------------------------------------ events
    def _event(self, e: Any) -> dict[str, Any]:
        d: dict[str, Any] = {"time": _num(e.time)}
        if e.lose:
            d["lose"] = [int(a) for a in e.lose]
        if e.add is not None:
            d["add"] = self._group(e.add)
        if e.reassign:
            if e.tasks is None:
                raise DumpError(f"the event at t = {e.time:g} reassigns agents without a task "
                                "map: it cannot be written to a scenario file")  # fmt: skip
            r: dict[str, Any] = {"agents": [int(a) for a in e.reassign]}
            r["tasks"] = Inline({t: self.fp_name(fp) for t, fp in e.tasks.items()})
            if e.primary is not None:
                r["primary"] = e.primary
            d["reassign"] = r
        return d
