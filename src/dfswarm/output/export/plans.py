"""A vehicle's plan from its track: take off, fly the reduced track, land or return home.

The track (every recorded sample from when the agent joins to its last active one) is reduced
with shapely's Douglas–Peucker ``simplify`` (no topology kept): every recorded position stays
within ``tolerance`` metres (horizontally) of the polyline through the kept waypoints, which
are recorded positions themselves; a run with its own altitudes keeps the points that hold
every recorded altitude within ``tolerance`` of the plan's too (:func:`keep_altitude`). The
items are MAVLink commands, shared by the QGroundControl ``.plan`` writer and the
``QGC WPL 110`` writer.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .run import RunData, need

# MAVLink MAV_CMD and MAV_FRAME numbers (common.xml)
NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
DO_CHANGE_SPEED = 178
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
FRAME_GLOBAL_TERRAIN_ALT = 10  # MAV_FRAME: altitude above the terrain (the vehicle follows it)
NAN = float("nan")


@dataclass(frozen=True)
class Item:
    """One mission item: a MAV_CMD with its frame and seven parameters (5–7: lat, lon, alt)."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class Plan:
    agent: int
    home: tuple[float, float, float]  # lat, lon, alt (0: the plan's altitudes are relative)
    items: list[Item]
    speed: float
    tolerance: float
    altitude_reference: str
    samples: int  # recorded track samples
    kept: np.ndarray  # sample indices of the waypoints (into the run's time axis)


def reduce_track(xy: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the recorded points that Douglas–Peucker keeps (always the first and last)."""
    shapely = need("shapely", "the plans")
    if len(xy) == 1 or np.all(xy == xy[0]):
        return np.array([0] if len(xy) == 1 else [0, len(xy) - 1])
    line = shapely.LineString(xy)
    kept = shapely.get_coordinates(line.simplify(tolerance, preserve_topology=False))
    # the simplified line's vertices are original points, in order: find their indices
    out, j = [], 0
    for p in kept:
        while not (xy[j, 0] == p[0] and xy[j, 1] == p[1]):
            j += 1
        out.append(j)
    return np.asarray(out)


def keep_altitude(z: np.ndarray, kept: np.ndarray, tolerance: float) -> np.ndarray:
    """``kept`` with the points added that keep every recorded altitude within ``tolerance`` of
    the plan's (linear between its waypoints, by sample): the worst one first, until none is
    off by more (a run whose agents choose their altitude)."""
    out = sorted(int(k) for k in kept)
    while True:
        worst, where = tolerance, -1
        for i, j in itertools.pairwise(out):
            if j - i < 2:
                continue
            line = np.interp(np.arange(i, j + 1), [i, j], [z[i], z[j]])
            off = np.abs(z[i : j + 1] - line)
            k = int(np.argmax(off))
            if off[k] > worst:
                worst, where = float(off[k]), i + k
        if where < 0:
            return np.asarray(out)
        out = sorted([*out, where])


def plan_for(run: RunData, agent: int) -> Plan | None:
    """The agent's plan (None if it never had a position)."""
    samples = run.present(agent)
    if samples.size == 0:
        return None
    xy = run.positions[samples, agent]
    tol = float(run.setting("tolerance", agent))
    kept = reduce_track(xy, tol)
    if run.altitude_series is not None:  # the waypoints follow the altitude too
        kept = keep_altitude(run.altitude(agent, samples)[0], kept, tol)
    alt, reference = run.altitude(agent, samples[kept])
    lon, lat = run.to_lonlat(xy[kept, 0], xy[kept, 1])
    speed = float(run.setting("speed", agent))
    rel = FRAME_GLOBAL_TERRAIN_ALT if run.above_terrain else FRAME_GLOBAL_RELATIVE_ALT
    items = [
        Item(NAV_TAKEOFF, rel, (0.0, 0.0, 0.0, NAN, lat[0], lon[0], alt[0])),
        Item(DO_CHANGE_SPEED, FRAME_MISSION, (1.0, speed, -1.0, 0.0, 0.0, 0.0, 0.0)),
    ]
    for i in range(1, len(kept)):
        items.append(Item(NAV_WAYPOINT, rel, (0.0, 0.0, 0.0, NAN, lat[i], lon[i], alt[i])))
    if run.setting("finish", agent) == "return":
        items.append(Item(NAV_RETURN_TO_LAUNCH, rel, (0.0,) * 7))  # type: ignore[arg-type]
    else:
        items.append(Item(NAV_LAND, rel, (0.0, 0.0, 0.0, NAN, lat[-1], lon[-1], 0.0)))
    return Plan(
        agent,
        (float(lat[0]), float(lon[0]), 0.0),
        items,
        speed,
        tol,
        reference,
        int(samples.size),
        samples[kept],
    )


def plans(run: RunData) -> list[Plan]:
    run.require_crs("a vehicle plan")
    return [p for a in range(run.n_agents) if (p := plan_for(run, a)) is not None]
