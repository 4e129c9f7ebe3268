"""Saving and loading results: a JSON summary, a NetCDF trajectory and a figure.

A run directory holds ``summary.json`` (small, human-readable), ``trajectory.nc`` (every
recorded array, NetCDF3 via SciPy so no extra dependency) and ``figure.png``; it is complete
or untouched (:mod:`dfswarm.output.rundir`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sim.state import MODE_NAMES, STATUS_NAMES
from .rundir import (  # re-exported: the writers' API lives in rundir
    FIGURE,
    RUN_MARKERS,
    SUMMARY,
    TRAJECTORY,
    OutputBusy,
    OutputError,
    atomic_path,
    check_output_dir,
    check_output_file,
    run_directory,
    write_atomic,
)

if TYPE_CHECKING:
    import xarray as xr

    from ..sim.result import Result


LENGTH_UNITS = "domain length unit"


def _version() -> str:
    from ..core.version import __version__

    return __version__


def _jsonable(x: Any) -> Any:
    """Plain Python for JSON: arrays to lists, NaN/inf to None, NumPy scalars to Python."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def _points(p: np.ndarray) -> list[list[float] | None]:
    """(n, 2) positions as [x, y] lists; None for an agent with no position (not yet joined)."""
    return [None if np.isnan(row).any() else [float(row[0]), float(row[1])] for row in p]


def initial_target_positions(result: Result) -> np.ndarray:
    """Every target's position at the first recorded time, (W, 2), scheduled or not."""
    t0 = float(result.time[0]) if len(result.time) else 0.0
    pts = [tg.position_at(t0) for task in result.scenario.tasks for tg in task.targets]
    return np.array(pts, float).reshape(-1, 2)


def summary(result: Result) -> dict[str, Any]:
    """The run in a JSON-safe dict (NaN becomes None: an agent that never joined)."""
    sc = result.scenario
    g = sc.grid
    dt, duration = result.dt, result.duration
    first = result.positions[0] if len(result.positions) else np.empty((0, 2))
    tasks = {
        name: {
            "initial_cost": result.task_cost[0, k],
            "final_cost": result.task_cost[-1, k],
            "weight": sc.tasks[k].weight,
        }
        for k, name in enumerate(result.task_names)
    }
    out = {
        "scenario": sc.name,
        "source": str(sc.source),
        "dfswarm_version": _version(),
        "law": result.law,
        "gains": result.gains()[0]["gains"],  # the first group's; every group's in "groups"
        "groups": result.gains(),
        "n_agents": int(result.positions.shape[1]),
        "n_tasks": len(sc.tasks),
        "steps": result.steps,
        "record_every": result.record_every,
        "samples": len(result.time),
        "dt": dt,
        "duration": duration,
        "time": result.time[-1],
        "stopped_early": result.stopped_early,
        "initial_cost": result.cost[0],
        "final_cost": result.cost[-1],
        "tasks": tasks,
        "initial_positions": _points(first),
        "final_positions": _points(result.final_positions()),
        "agent_status": result.final_status,
        "modes_final": [MODE_NAMES[int(m)] for m in result.mode[-1]],
        "targets": _points(initial_target_positions(result)),
        "target_tasks": [result.task_names[int(k)] for k in result.target_task],
        "grid": {"bounds": g.bounds, "spacing": g.spacing, "shape": g.shape},
        "pf_methods": dict(result.pf_methods),
        "wall_time_s": result.wall_time_s,
    }
    if getattr(sc, "safety", None) is not None:
        out["safety"] = safety_summary(result)
    comm = communication_summary(result)
    if comm is not None:
        out["communication"] = comm
    if result.altitudes is not None:  # above take-off, last known (NaN: never placed)
        z = result.altitudes
        ok = ~np.isnan(z)
        last = z.shape[0] - 1 - np.argmax(ok[::-1], axis=0)
        out["final_altitudes"] = [None if not ok[:, a].any() else float(z[last[a], a])
                                  for a in range(z.shape[1])]  # fmt: skip
        ground = ground_elevation(result)
        if ground is not None:  # the altitudes are heights above it
            out["terrain"] = terrain_summary(result, ground)
    return _jsonable(out)


def safety_summary(result: Result) -> dict[str, Any]:
    """The safety filter's record: separation kept, zones, agents it held still (deadlock)."""
    cfg = result.scenario.safety
    held = result.extra.get("safety_held_s")
    dist = result.extra.get("safety_min_distance")
    longest = np.nan_to_num(held).max(axis=0) if held is not None and len(held) else np.zeros(0)
    stuck = np.flatnonzero(longest >= cfg.hold_time)
    return {
        "min_separation": cfg.min_separation,
        "obstacles": len(cfg.zones),
        "smallest_distance": float(np.min(dist)) if dist is not None and len(dist) else None,
        "hold_time_s": cfg.hold_time,
        "deadlocked": [{"agent": int(a), "longest_hold_s": float(longest[a])} for a in stuck],
        "held_at_end": [int(a) for a in np.flatnonzero(held[-1] >= cfg.hold_time)]
        if held is not None and len(held)
        else [],
    }


def communication_summary(result: Result) -> dict[str, Any] | None:
    """Settings and measured costs of decentralised execution (None with global knowledge)."""
    c = getattr(result.scenario, "communication", None)
    x = result.extra
    if c is None or c.is_global or "estimate_error" not in x:
        return None
    err = np.asarray(x["estimate_error"], float)
    fin = err[np.isfinite(err)]
    return {
        "knowledge": c.knowledge,
        "range": c.range if np.isfinite(c.range) else None,  # None: unlimited
        "loss": c.loss,
        "delay_steps": c.delay,
        "period_steps": c.period,
        "max_age_s": c.max_age if np.isfinite(c.max_age) else None,
        "seed": c.seed,
        "estimate_error_mean": float(fin.mean()) if fin.size else None,
        "estimate_error_final_mean": float(np.nanmean(err[-1])) if fin.size else None,
        "estimate_error_max": float(fin.max()) if fin.size else None,
        "messages_sent": int(x["messages_total"][-1]),  # broadcasts
        "bytes_sent": int(x["bytes_total"][-1]),
        "messages_dropped": int(x["dropped_total"][-1]),  # links that lost their message
        "mean_neighbors": float(np.nanmean(x["neighbors"])),
        "components_final": int(x["components"][-1]),
        "components_max": int(np.max(x["components"])),
        "note": "counts since t = 0 (36 bytes per table entry); estimate error = "
        "|max(0, E_i) - max(0, E)|_1 / |max(0, E)|_1 per agent, over the recorded samples",
    }


# ------------------------------------------------------------------ NetCDF
def ground_elevation(result: Result) -> np.ndarray | None:
    """(T, N) the terrain's elevation under each agent at each sample (NaN before it joins),
    for a mission over ``[domain] terrain``; None for any other."""
    terrain = getattr(result.scenario, "terrain", None)
    return None if terrain is None else terrain.at(result.positions)


def terrain_summary(result: Result, ground: np.ndarray) -> dict[str, Any]:
    """The ground under the run: its file, its range, and the largest vertical speed that
    following it took (height change and ground change together, between samples)."""
    terrain = result.scenario.terrain
    assert result.altitudes is not None
    climb = np.diff(result.altitudes + ground, axis=0) / np.diff(result.time)[:, None]
    return {"file": terrain.source, "elevation_min": float(terrain.elevation.min()),
            "elevation_max": float(terrain.elevation.max()),
            "max_vertical_speed_m_s": float(np.nanmax(np.abs(climb), initial=0.0)),
            "note": "altitudes are heights above the ground under each agent; above the "
            "terrain's datum: ground_elevation + altitudes (trajectory.nc)"}  # fmt: skip


def _altitude_var(result: Result, var, units: str) -> dict[str, Any]:
    """The ``altitudes`` variable of an altitude mission (nothing for a planar one), and the
    ``ground_elevation`` under the agents of one over terrain."""
    if result.altitudes is None:
        return {}
    ground = ground_elevation(result)
    if ground is None:
        return {"altitudes": var(("time", "agent"), result.altitudes, "agent altitude", units,
                                 comment="above take-off (the ground at z = 0); NaN before an "
                                 "agent joins")}  # fmt: skip
    return {
        "altitudes": var(("time", "agent"), result.altitudes, "agent altitude", units,
                         comment="above the ground under the agent ([domain] terrain; the "
                         "agents follow it); NaN before an agent joins"),
        "ground_elevation": var(("time", "agent"), ground, "terrain elevation under the agent",
                                units, comment="the mission's [domain] terrain, bilinear "
                                "between its cells; above the terrain's datum an agent flies "
                                "at ground_elevation + altitudes"),
    }  # fmt: skip


def to_dataset(result: Result) -> xr.Dataset:
    """The Result as an xarray Dataset (NetCDF3-safe types: float64, int32, int8)."""
    import xarray as xr

    sc = result.scenario
    g = sc.grid
    dt, duration = result.dt, result.duration
    L = LENGTH_UNITS
    xy = "last axis: 0 = x, 1 = y"

    def var(dims, data, long_name, units, **attrs):
        return xr.Variable(dims, data, {"long_name": long_name, "units": units, **attrs})

    mode_codes = sorted(MODE_NAMES)
    data = {
        "positions": var(
            ("time", "agent", "xy"),
            result.positions,
            "agent position",
            L,
            comment="NaN before an agent joins; a lost agent keeps its last position; " + xy,
        ),
        "headings": var(("time", "agent"), result.headings, "agent heading", "rad"),
        **_altitude_var(result, var, L),
        "cost": var(("time",), result.cost, "mission cost J = sum_k w_k J_k (Eq. 7)", "1"),
        "task_cost": var(("time", "task"), result.task_cost, "task cost J_k (Eq. 7)", "1"),
        "mode": var(
            ("time", "agent"),
            result.mode.astype(np.int8),
            "control mode",
            "1",
            flag_values=np.array(mode_codes, np.int8),
            flag_meanings=" ".join(MODE_NAMES[c] for c in mode_codes),
        ),
        "status": var(
            ("time", "agent"),
            result.status.astype(np.int8),
            "agent status",
            "1",
            flag_values=np.array(sorted(STATUS_NAMES), np.int8),
            flag_meanings=" ".join(STATUS_NAMES[c] for c in sorted(STATUS_NAMES)),
        ),
        "membership": var(
            ("time", "agent", "task"),
            result.membership.astype(np.int8),
            "agent serves task (1) or not (0)",
            "1",
        ),
        "target_positions": var(
            ("time", "target", "xy"),
            result.target_positions,
            "target position",
            L,
            comment="NaN while the target does not exist; " + xy,
        ),
        "target_task": var(
            ("target",),
            np.asarray(result.target_task, np.int32),
            "task index of the target",
            "1",
        ),
        "final_desired": var(
            ("task", "x", "y"),
            np.asarray(result.final_desired, float).reshape(-1, *g.shape),
            "desired task DF D* at the final time (Eq. 5, 17)",
            "1",
        ),
        "final_error": var(
            ("task", "x", "y"),
            np.asarray(result.final_error, float).reshape(-1, *g.shape),
            "task error function E = D* - D at the final time (Eq. 6)",
            "1",
        ),
    }
    coords = {
        "time": var(("time",), np.asarray(result.time, float), "time", "s"),
        "agent": var(
            ("agent",),
            np.arange(result.positions.shape[1], dtype=np.int32),
            "agent index (file order, then agents added by events)",
            "1",
        ),
        "task": var(
            ("task",),
            np.arange(len(sc.tasks), dtype=np.int32),
            "task index (names in the global attribute task_names)",
            "1",
        ),
        "target": var(
            ("target",),
            np.arange(result.target_task.size, dtype=np.int32),
            "target index (every target of every task, in task order)",
            "1",
        ),
        "x": var(("x",), g.xs, "cell centre x", L),
        "y": var(("y",), g.ys, "cell centre y", L),
    }
    if communication_summary(result) is not None:
        x = result.extra
        data["estimate_error"] = var(("time", "agent"), np.asarray(x["estimate_error"], float),
                                     "agent's estimate error |max(0,E_i)-max(0,E)|_1/|max(0,E)|_1",
                                     "1")  # fmt: skip
        data["neighbors"] = var(("time", "agent"), np.asarray(x["neighbors"], float),
                                "agents within communication range", "1")  # fmt: skip
        data["components"] = var(("time",), np.asarray(x["components"], float),
                                 "connected components of the communication graph",
                                 "1")  # fmt: skip
    if "safety_held_s" in result.extra:  # the scenario's safety filter ran
        held = np.asarray(result.extra["safety_held_s"], float)
        dmin = np.asarray(result.extra["safety_min_distance"], float)
        what = "time the safety filter has held the agent still"
        data["safety_held_s"] = var(("time", "agent"), held, what, "s")
        what = "smallest distance between two active agents"
        data["safety_min_distance"] = var(("time",), dmin, what, L)
    if result.target_task.size == 0:  # SciPy cannot read back a zero-length dimension
        for name in ("target_positions", "target_task"):
            del data[name]
        del coords["target"]
    (x0, x1), (y0, y1) = g.bounds
    attrs: dict[str, Any] = {
        "title": f"dfswarm run of scenario {sc.name}",
        "scenario": sc.name,
        "source": str(sc.source),
        "law": result.law,
        "dt": dt,
        "duration": duration,
        "spacing": float(g.spacing),
        "bounds": np.array([x0, x1, y0, y1], float),
        "bounds_order": "xmin xmax ymin ymax",
        "task_names": json.dumps(result.task_names),
        "task_weights": np.array([t.weight for t in sc.tasks], float),
        "dfswarm_version": _version(),
        "mode_codes": ", ".join(f"{c}: {MODE_NAMES[c]}" for c in mode_codes),
        "status_codes": ", ".join(f"{c}: {n}" for c, n in sorted(STATUS_NAMES.items())),
        "stopped_early": np.int8(result.stopped_early),
        "wall_time_s": float(result.wall_time_s),
        "pf_methods": json.dumps(dict(result.pf_methods)),
        "footprint_support": footprint_support(result),  # per agent, LENGTH_UNITS
    }
    attrs.update({f"gain_{k}": v for k, v in result.gains()[0]["gains"].items()})
    attrs["groups"] = json.dumps(result.gains())
    geo = getattr(sc, "geo", None)
    if geo is not None:  # a mission on a map: what the exporters need
        attrs["geo"] = json.dumps(_jsonable(geo_record(result)))
        if geo.get("crs_wkt"):
            attrs["crs_wkt"] = geo["crs_wkt"]
    return xr.Dataset(data, coords=coords, attrs=attrs)


def geo_record(result: Result) -> dict[str, Any]:
    """A georeferenced run's place on the Earth, its keep-out zones (metres, the mission's
    frame) and each agent's plan settings (``trajectory.nc``'s ``geo``
    attribute, read by :mod:`dfswarm.output.export`)."""
    sc = result.scenario
    zones: list[dict[str, Any]] = []
    for z in getattr(sc.safety, "zones", ()) or ():
        if hasattr(z, "radius"):
            zones.append({"shape": "disk", "center": list(z.center), "radius": z.radius})
        else:
            zones.append({"shape": "polygon", "vertices": np.asarray(z.vertices).tolist()})
    return {**(sc.geo or {}), "zones": zones}


def footprint_support(result: Result) -> np.ndarray:
    """Each agent's reach: the largest support radius of its DFs (as it joined)."""
    sc = result.scenario
    first = sc.tasks[0].name
    return np.array([max(f.support for f in g.task_footprints(first).values())
                     for g in sc.all_groups() for _ in range(len(g))], float)  # fmt: skip


def load_trajectory(path: str | Path) -> xr.Dataset:
    """Read a trajectory.nc (or the one in a run directory) fully into memory."""
    import xarray as xr

    p = Path(path)
    if p.is_dir():
        p = p / TRAJECTORY
    with xr.open_dataset(p, engine="scipy") as ds:
        return ds.load()


def write_result_files(result: Result, directory: str | Path, figure: bool = True) -> Path:
    """Write summary.json, trajectory.nc and (if ``figure``) figure.png into ``directory``
    (an existing directory, usually the staging directory of :func:`run_directory`)."""
    directory = Path(directory)
    text = json.dumps(summary(result), indent=2, allow_nan=False) + "\n"
    ds = to_dataset(result)
    write_atomic(directory / TRAJECTORY, lambda p: ds.to_netcdf(p, engine="scipy"))
    if figure:
        write_atomic(directory / FIGURE, lambda p: _write_figure(result, p))
    write_atomic(directory / SUMMARY, lambda p: _write_text(p, text))
    return directory


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def save_result(
    result: Result, directory: str | Path, figure: bool = True, overwrite: bool = True
) -> Path:
    """Write summary.json, trajectory.nc and (if ``figure``) figure.png as the run directory
    ``directory``: complete or not at all (see :func:`run_directory`). An earlier run there is
    replaced (``overwrite``, the default here) only once the new one is complete; a directory
    holding anything else is refused. Returns the directory.
    """
    with run_directory(directory, overwrite=overwrite) as stage:
        write_result_files(result, stage, figure)
    return Path(directory)


def _write_figure(result: Result, path: Path) -> None:
    from .plot import figure_for, render_png

    fig = figure_for(result)
    render_png(fig, path)


__all__ = [
    "FIGURE",
    "RUN_MARKERS",
    "SUMMARY",
    "TRAJECTORY",
    "OutputBusy",
    "OutputError",
    "atomic_path",
    "check_output_dir",
    "check_output_file",
    "load_trajectory",
    "run_directory",
    "save_result",
    "summary",
    "to_dataset",
    "write_atomic",
    "write_result_files",
]
