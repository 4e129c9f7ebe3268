"""The live mission as a scenario file: what ``dfswarm run`` replays from the current state.

The live state becomes a :class:`dfswarm.Scenario` that starts now (:func:`live_scenario`):
the active agents at their current poses as the initial positions (one group per group and
task map), the current targets (where they are now; waypoint and appear/vanish times shifted
so that now is t = 0) and regions (painted demand is disk regions), every group's law and
gains and vehicle, the safety filter's settings and keep-out zones, the communication model.
Lost agents and events still to come are left out (a comment says so). That scenario is
written by the mission layer's :func:`dfswarm.mission.dump.scenario_files` (raster data as
``.npy`` files beside the TOML) and loaded back with :func:`scenario_from_dict` before
anything is returned, so a mission that would not validate is refused with the loader's
one-line message.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...core.tasks import Schedule, Target
from ...mission.dump import DumpError, scenario_files
from ...mission.load import ScenarioError, scenario_from_dict
from ...sim.scenario import AgentGroup, RandomLosses, Scenario
from ...sim.state import Status
from .session import LiveError


def mission_files(mission, stem: str = "mission") -> dict[str, bytes]:
    """``{file name: content}``: ``<stem>.toml`` and any ``.npy`` it refers to."""
    with mission.lock:
        sc, now = live_scenario(mission), mission.state.time
    header = (
        f"Saved by `dfswarm serve` at t = {now:g} s of a live run of {mission.scenario.name!r}:\n"
        "current poses, targets, regions, laws and gains; lost agents and events still to come "
        "are left out."
    )
    try:
        files = scenario_files(sc, stem, header)
    except DumpError as exc:
        raise LiveError(f"save: {exc}") from None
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


def live_scenario(mission) -> Scenario:
    """The live mission as a scenario that starts now (the caller holds the mission's lock)."""
    sim, s, sc = mission.sim, mission.state, mission.scenario
    now = s.time
    groups, laws = [], []
    for gi, (grp, law) in enumerate(zip(sim.groups, sim.laws, strict=True)):
        members = np.flatnonzero((s.group == gi) & (s.status == Status.ACTIVE))
        # agents of one group that events gave other tasks are a group of their own
        parts: dict[tuple, list[int]] = {}
        for a in members:
            key = (tuple((t, id(fp)) for t, fp in s.taskmaps[a].items()), s.primary[a])
            parts.setdefault(key, []).append(int(a))
        for part in parts.values():
            groups.append((grp, part))
            laws.append(law)
    if not groups:
        raise LiveError("save: no active agent left (a scenario needs at least one)")
    # one law for every group: the mission's; else each group that differs carries its own
    shared = all(lw == laws[0] for lw in laws)
    top = laws[0] if shared else sc.law
    agents = [
        AgentGroup(
            positions=s.positions[part],
            footprints=dict(s.taskmaps[part[0]]),
            law=None if lw == top else lw,
            max_speed=grp.max_speed,
            headings=s.headings[part],
            primary=s.primary[part[0]],
            weights=grp.weights,
            name=grp.name,
            vehicle=grp.vehicle,
            altitudes=None if s.altitudes is None or grp.altitudes is None else s.altitudes[part],
            altitude_limits=grp.altitude_limits,
            altitude_gain=grp.altitude_gain,
        )
        for (grp, part), lw in zip(groups, laws, strict=True)
    ]
    tasks = [
        dataclasses.replace(
            task,
            targets=[x for tg in task.targets if (x := _target(tg, now)) is not None],
            regions=[
                dataclasses.replace(r, schedule=sched)
                for r in task.regions
                if (sched := _shift(r.schedule, now)) is not None
            ],
        )
        for task in sim.tasks
    ]
    losses = None
    if sc.random_losses is not None:
        rl = sc.random_losses
        losses = RandomLosses(rl.rate, rl.seed, max(0.0, rl.start - now))
    return Scenario(
        grid=sim.grid,
        agents=agents,
        tasks=tasks,
        law=top,
        dt=sim.dt,
        duration=sim.duration,
        stop_tolerance=sc.stop_tolerance,
        record_every=sc.record_every,
        random_losses=losses,
        communication=sc.communication,
        name=f"{sc.name}-live",
        footprints=sc.footprints,
        notes=f"{sc.name!r} as it stood at t = {now:g} s of a live run.",
        safety=sc.safety,
        controller=sc.controller,
        geo=_geo(sc.geo, sum(len(g) for g in agents)),
    )


def _geo(geo: Mapping[str, Any] | None, n_agents: int) -> Mapping[str, Any] | None:
    """The mission's georeference; its per-agent plan settings only while they still describe
    the agents (an agent added live has none)."""
    if not geo:
        return geo
    per_agent = geo.get("agents")
    if per_agent and any(len(v) != n_agents for v in per_agent.values()):
        return {**geo, "agents": None}
    return geo


def _shift(sched: Schedule, now: float) -> Schedule | None:
    """The schedule with now as t = 0; None when the term has vanished already."""
    if sched.vanish <= now:
        return None
    appear = sched.appear - now if math.isfinite(sched.appear) and sched.appear > now else -math.inf
    return Schedule(appear, sched.vanish - now if math.isfinite(sched.vanish) else math.inf)


def _target(tg: Target, now: float) -> Target | None:
    sched = _shift(tg.schedule, now)
    if sched is None:
        return None
    if tg.waypoints is not None:
        w = np.array(tg.waypoints, dtype=float)
        w[:, 0] -= now
        return Target(tg.footprint, (w[0, 1], w[0, 2]), waypoints=w, heading=tg.heading,
                      schedule=sched)  # fmt: skip
    x, y = tg.position_at(now)
    return Target(tg.footprint, (x, y), tg.velocity, heading=tg.heading, schedule=sched)
