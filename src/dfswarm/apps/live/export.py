"""The live mission as a scenario file: what ``dfswarm run`` replays from the current state.

The file starts where the live run is now: the active agents at their current poses as the
initial positions, the current targets (where they are now; waypoint and appear/vanish times
shifted so that now is t = 0) and regions (painted demand is disk regions), every group's law
and gains. Lost agents and events still to come are left out (a comment says so); raster data
(raster footprints and regions, σ images) is written as ``.npy`` files beside the TOML.
Before anything is returned the text is loaded back with :func:`scenario_from_dict`, so a
mission that would not validate is refused with the loader's one-line message.
"""

from __future__ import annotations

import io
import math
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ...core.footprints import DiskFootprint, GaussianFootprint, RasterFootprint
from ...core.tasks import DiskRegion, PolygonRegion, RasterRegion
from ...mission.load import ScenarioError, scenario_from_dict
from ...sim.state import Status
from .session import LiveError


def mission_files(mission, stem: str = "mission") -> dict[str, bytes]:
    """``{file name: content}``: ``<stem>.toml`` and any ``.npy`` it refers to."""
    import tomli_w

    with mission.lock:
        doc, arrays = _document(mission, stem)
    header = (
        f"# Saved by `dfswarm serve` at t = {mission.state.time:g} s of a live run of "
        f"{mission.scenario.name!r}:\n# current poses, targets, regions, laws and gains; lost "
        "agents and events still to come are left out.\n"
    )
    files = {f"{stem}.toml": (header + tomli_w.dumps(doc)).encode()}
    for name, arr in arrays.items():
        buf = io.BytesIO()
        np.save(buf, np.asarray(arr, dtype=float), allow_pickle=False)
        files[name] = buf.getvalue()
    _check(files, stem)
    return files


def _check(files: dict[str, bytes], stem: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        for name, data in files.items():
            (Path(d) / name).write_bytes(data)
        try:
            scenario_from_dict(
                tomllib.loads(files[f"{stem}.toml"].decode()), source=f"{stem}.toml", base_dir=d
            )
        except ScenarioError as exc:
            raise LiveError(f"save: the mission would not validate: {exc}") from None


def _document(mission, stem: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    sim, s, sc = mission.sim, mission.state, mission.scenario
    now = s.time
    arrays: dict[str, np.ndarray] = {}
    names: dict[int, str] = {id(fp): n for n, fp in sc.footprints.items()}
    footprints: dict[str, dict[str, Any]] = {}

    def fp_name(fp) -> str:
        name = names.get(id(fp))
        if name is None:  # not one of the file's: give it a name
            name = names[id(fp)] = f"footprint{len(names)}"
        if name not in footprints:
            footprints[name] = _footprint(fp, f"{stem}.footprint-{name}.npy", arrays)
        return name

    tasks = []
    for k, task in enumerate(sim.tasks):
        t: dict[str, Any] = {
            "name": task.name,
            "weight": task.weight,
            "penalty_power": task.penalty.power,
        }
        sigma = task.sigma
        if isinstance(sigma, np.ndarray):
            file = f"{stem}.sigma-{k}.npy"
            arrays[file] = sigma.T[::-1]  # field [ix, iy] to image rows from the top
            t["sigma"] = file
        elif not callable(sigma):
            t["sigma"] = float(sigma)
        targets = [x for tg in task.targets if (x := _target(tg, now, fp_name)) is not None]
        regions = []
        for j, r in enumerate(task.regions):
            x = _region(r, now, f"{stem}.region-{k}-{j}.npy", arrays)
            if x is not None:
                regions.append(x)
        if targets:
            t["targets"] = targets
        if regions:
            t["regions"] = regions
        tasks.append(t)

    agents = []
    for gi, (grp, law) in enumerate(zip(sim.groups, sim.laws, strict=True)):
        members = np.flatnonzero((s.group == gi) & (s.status == Status.ACTIVE))
        if members.size == 0:
            continue
        a: dict[str, Any] = {
            "positions": s.positions[members].tolist(),
            "headings": s.headings[members].tolist(),
        }
        a["tasks"] = {tk: fp_name(fp) for tk, fp in s.taskmaps[members[0]].items()}
        if s.primary[members[0]] is not None:
            a["primary"] = s.primary[members[0]]
        if grp.weights:
            a["weights"] = {tk: float(w) for tk, w in grp.weights.items()}
        if grp.max_speed is not None:
            a["max_speed"] = float(grp.max_speed)
        if grp.name:
            a["name"] = grp.name
        a["controller"] = {
            "law": law.name,
            **{g: float(v) for g, v in law.gains().items() if v is not None},
        }
        agents.append(a)
    if not agents:
        raise LiveError("save: no active agent left (a scenario needs at least one)")

    (x0, x1), (y0, y1) = sim.grid.bounds
    doc: dict[str, Any] = {
        "name": f"{sc.name}-live",
        "description": f"{sc.name!r} as it stood at t = {now:g} s of a live run.",
        "domain": {"bounds": [[x0, x1], [y0, y1]], "spacing": float(sim.grid.spacing)},
        "footprints": footprints,
        "agents": agents,
        "tasks": tasks,
        "simulation": {"dt": sim.dt, "duration": sim.duration, "record_every": sc.record_every},
    }
    if sc.stop_tolerance is not None:
        doc["simulation"]["stop_tolerance"] = float(sc.stop_tolerance)
    if sc.random_losses is not None:
        rl = sc.random_losses
        doc["losses"] = {"rate": rl.rate, "seed": rl.seed, "start": max(0.0, rl.start - now)}
    return doc, arrays


def _footprint(fp, file: str, arrays) -> dict[str, Any]:
    if isinstance(fp, GaussianFootprint):
        d = {"shape": "gaussian", "amplitude": fp.amplitude, "sigma": fp.sigma}
        if fp.radius is not None:
            d["radius"] = fp.radius
        return d
    if isinstance(fp, DiskFootprint):
        d = {"shape": "disk", "amplitude": fp.amplitude, "radius": fp.radius}
        if fp.edge is not None:
            d["edge"] = fp.edge
        return d
    if isinstance(fp, RasterFootprint):
        arrays[file] = fp.values
        return {"shape": "raster", "file": file, "cell": fp.cell, "oriented": fp.oriented}
    raise LiveError(f"save: a {type(fp).__name__} cannot be written to a scenario file")


def _schedule(sched, now: float) -> dict[str, float] | None:
    """appear/vanish relative to now; None when the term has vanished already."""
    if sched.vanish <= now:
        return None
    out = {}
    if math.isfinite(sched.appear) and sched.appear > now:
        out["appear"] = sched.appear - now
    if math.isfinite(sched.vanish):
        out["vanish"] = sched.vanish - now
    return out


def _target(tg, now: float, fp_name) -> dict[str, Any] | None:
    sched = _schedule(tg.schedule, now)
    if sched is None:
        return None
    d: dict[str, Any] = {"footprint": fp_name(tg.footprint), **sched}
    if tg.heading:
        d["heading"] = float(tg.heading)
    if tg.waypoints is not None:
        w = np.array(tg.waypoints, float)
        w[:, 0] -= now
        d["waypoints"] = w.tolist()
    else:
        d["positions"] = [[float(v) for v in tg.position_at(now)]]
        if any(tg.velocity):
            d["velocity"] = [float(v) for v in tg.velocity]
    return d


def _region(r, now: float, file: str, arrays) -> dict[str, Any] | None:
    sched = _schedule(r.schedule, now)
    if sched is None:
        return None
    if isinstance(r, DiskRegion):
        d = {"shape": "disk", "center": [float(v) for v in r.center], "radius": float(r.radius)}
    elif isinstance(r, PolygonRegion):
        d = {"shape": "polygon", "vertices": np.asarray(r.vertices, float).tolist()}
    elif isinstance(r, RasterRegion):
        arrays[file] = r.image
        d = {"shape": "raster", "file": file}
        if r.bounds is not None:
            d["bounds"] = [list(r.bounds[0]), list(r.bounds[1])]
    else:
        raise LiveError(f"save: a {type(r).__name__} cannot be written to a scenario file")
    return {**d, "level": float(r.level), **sched}
