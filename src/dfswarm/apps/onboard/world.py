"""``dfswarm world MISSION --out DIR``: the vehicles and the environment, without hardware.

The world is a driver of the one :class:`~dfswarm.sim.simulator.Simulator`, like
``simulate()`` and the live server: every ``dt`` of wall-clock time it steps the mission with
each vehicle's last ``cmd_vel`` as an outside command (the laws run in the agents, not here),
applies the mission's events, and publishes every active vehicle's ``odom``, the world's
status (``dfswarm/world``) and a ROS 2 ``clock`` (mission time). An agent whose commands stop
for ``max_age`` is marked lost (its vehicle leaves the mission, as an event's loss); the
world's own stalls (a gap over :data:`STALL_S` between two of its polls, a starved process)
do not count toward that silence. Before
the start it publishes the initial poses and waits for every agent to report (its first
``cmd_vel``); mission time 0 is when the last one did. At the end it writes ``summary.json``,
``trajectory.nc`` (each sample stamped with mission and wall-clock time, ``wall_time``) and
``figure.png`` as ``dfswarm run`` does, complete or not at all.

Only one world may serve a domain and namespace: at start a world listens for another
world's status (DDS discovery) for :data:`DISCOVERY_S`, announcing its own; of two, the one
created later refuses to run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from ..common import BadInput, RunFailed, handled, load, out_path
from . import wire
from .options import dds_options, open_from, topics_from

DISCOVERY_S = 3.0  # s a world listens for another one before it runs (SPDP every 1 s)
START_TIMEOUT_S = 120.0
STALL_S = 0.25  # s: a gap between two polls longer than this is the world's own stall
MAX_CATCH_UP = 10  # steps per wake when the world is late (then it falls behind, counted)


class AnotherWorld(Exception):
    """A world already serves this domain and namespace."""


def _created(world_id: str) -> tuple[float, str]:
    try:
        return float(world_id.rsplit(":", 1)[1]), world_id
    except (IndexError, ValueError):
        return -math.inf, world_id


class WorldLoop:
    """The world on a transport (a test may drive it with an in-memory transport)."""

    def __init__(
        self,
        scenario: Any,
        transport: Any,
        topics: wire.Topics,
        *,
        max_age: float,
        duration: float | None = None,
        world_id: str = "",
    ) -> None:
        from ...sim.recorder import Recorder
        from ...sim.simulator import Simulator

        m = wire.types()
        self.sc, self.tr, self.topics = scenario, transport, topics
        self.sim = Simulator(scenario, duration=duration, threads=1)
        self.state = self.sim.reset()
        self.rec = Recorder(scenario.record_every)
        self.max_age = float(max_age)
        self.world_id = world_id
        n = self.state.n_agents
        self.cmd = [transport.subscribe(topics.cmd_vel_of(k), m.Twist) for k in range(n)]
        self.know = transport.subscribe(
            topics.knowledge, m.Knowledge, depth=wire.KNOWLEDGE_DEPTH * n
        )
        self.others = transport.subscribe(topics.world, m.WorldStatus)
        self.body = np.zeros((n, 3))  # last cmd_vel: body-frame vx, vy, heading rate
        # when each agent's last command came, on the world's listening clock: wall time
        # less the world's own stalls (a starved world must not blame the agents)
        self.cmd_wall = np.full(n, -math.inf)
        self.listened = 0.0
        self._last_poll: float | None = None
        self.modes = np.full(n, -1, dtype=np.int8)
        self.start_wall = 0.0
        self.malformed = 0
        self.malformed_total = 0
        self.late_steps = 0
        self.silent: list[dict[str, Any]] = []  # agents lost because their commands stopped
        self.wall_of_sample = math.nan
        self.sim.probes["wall_time"] = lambda sim, st, ev: self.wall_of_sample

    # -------------------------------------------------------------- messages
    def poll(self, now: float) -> None:
        gap = 0.0 if self._last_poll is None else now - self._last_poll
        self.listened += min(max(gap, 0.0), STALL_S)
        self._last_poll = now
        for k, sub in enumerate(self.cmd):
            got = sub.take()
            if got:
                tw = got[-1]
                vals = (tw.linear.x, tw.linear.y, tw.angular.z)
                if all(math.isfinite(v) for v in vals):
                    self.body[k] = vals
                    self.cmd_wall[k] = self.listened
                else:
                    self.malformed += 1
        for msg in self.know.take():
            s = int(msg.sender)
            if 0 <= s < len(self.modes) and int(msg.version) == wire.SCHEMA_VERSION:
                self.modes[s] = int(msg.mode)
            else:
                self.malformed += 1
        self.malformed_total = self.malformed + sum(s.malformed for s in self.cmd)

    def check_alone(self) -> None:
        """Raise :class:`AnotherWorld` if another world's status is heard that was created
        before this one."""
        me = _created(self.world_id)
        for st in self.others.take():
            if st.world_id != self.world_id and _created(st.world_id) < me:
                raise AnotherWorld(
                    f"another world ({st.world_id}, mission {st.mission!r}) "
                    f"already serves {self.topics.world}"
                )

    def publish(self) -> None:
        st = self.state
        t = st.time
        for k in np.flatnonzero(st.active):
            p, th = st.positions[k], float(st.headings[k])
            v = st.velocities[k]
            self.tr.publish(
                self.topics.odom_of(int(k)),
                wire.odometry(
                    int(k), t, (float(p[0]), float(p[1]), th), (float(v[0]), float(v[1]))
                ),
            )
        self.publish_status()
        m = wire.types()
        self.tr.publish(self.topics.clock, m.Clock(wire.stamp(t)))

    def publish_status(self, finished: bool = False) -> None:
        m = wire.types()
        st = self.state
        running = self.start_wall > 0 and not finished
        cost = float(self.sim.evaluate(st).cost)
        self.tr.publish(
            self.topics.world,
            m.WorldStatus(
                wire.SCHEMA_VERSION,
                self.world_id,
                self.sc.name,
                self.start_wall,
                st.time,
                running,
                finished,
                [int(s) for s in st.status],
                cost,
            ),
        )

    # -------------------------------------------------------------- time
    def ready(self) -> np.ndarray:
        """The agents active now that have not reported yet."""
        return np.flatnonzero(self.state.active & ~np.isfinite(self.cmd_wall))

    def start(self, now: float) -> None:
        self.start_wall = now
        missing = self.ready()
        if missing.size:
            self._lose(missing, now, "never reported")
        self.cmd_wall[np.isfinite(self.cmd_wall)] = self.listened  # max_age counts from here

    def _lose(self, agents: np.ndarray, now: float, why: str) -> None:
        self.state = self.sim.lose_agents(self.state, [int(a) for a in agents])
        for a in agents:
            self.silent.append(
                {
                    "agent": int(a),
                    "time": float(self.state.time),
                    "wall_time": float(now),
                    "why": why,
                }
            )

    def due(self, now: float) -> int:
        """Steps due by wall time ``now``."""
        return int(math.floor((now - self.start_wall) / self.sim.dt + 1e-9)) - self.state.step

    def step(self, now: float) -> None:
        """One step of dt with every active vehicle's last command."""
        st = self.state
        stale = np.flatnonzero(st.active & (self.listened - self.cmd_wall > self.max_age))
        if stale.size:
            self._lose(stale, now, f"no cmd_vel for {self.max_age:g} s")
            st = self.state
        ev = self.sim.evaluate(st)
        self.record(ev, now)
        u = np.full((st.n_agents, 2), np.nan)
        act = np.flatnonzero(st.active)
        th = st.headings[act]
        c, s = np.cos(th), np.sin(th)
        bx, by = self.body[act, 0], self.body[act, 1]
        u[act, 0], u[act, 1] = c * bx - s * by, s * bx + c * by
        self.state, _ = self.sim.step(st, command=u)

    def record(self, ev: Any, now: float, force: bool = False) -> None:
        self.wall_of_sample = now
        mode = np.where(self.state.active, self.modes[: self.state.n_agents], -1).astype(np.int8)
        self.rec.record(self.sim, self.state, dataclasses.replace(ev, mode=mode), force=force)

    def finished(self) -> bool:
        return self.sim.finished(self.state)

    def result(self) -> Any:
        self.record(self.sim.evaluate(self.state), self.tr.clock(), force=True)
        return self.rec.result(self.sim)


def write_run(world: WorldLoop, result: Any, stage: Path, figure: bool) -> None:
    """summary.json (with an ``onboard`` section), trajectory.nc (with ``wall_time``) and the
    figure, into the staging directory."""
    from ...output.io import SUMMARY, TRAJECTORY, to_dataset, write_atomic, write_result_files

    write_result_files(result, stage, figure=figure)
    ds = to_dataset(result)
    wall = np.asarray(result.extra["wall_time"], float)
    ds["wall_time"] = (
        "time",
        wall,
        {
            "long_name": "wall-clock time of the sample",
            "units": "s",
            "comment": "Unix time: s since 1970-01-01 UTC",
        },
    )
    write_atomic(stage / TRAJECTORY, lambda p: ds.to_netcdf(p, engine="scipy"))
    summ = json.loads((stage / SUMMARY).read_text(encoding="utf-8"))
    summ["onboard"] = {
        "start_wall_time": world.start_wall,
        "max_age_s": world.max_age,
        "lost_silent": world.silent,
        "malformed_dropped": int(world.malformed_total),
        "late_steps": world.late_steps,
        "cpu_s": time.process_time(),  # the world process's CPU time so far
        "namespace": world.topics.namespace,
        "note": "mission time 0 = start_wall_time; the laws ran in the agent processes; "
        "mode = what each agent reported",
    }
    text = json.dumps(summ, indent=2, allow_nan=False) + "\n"
    write_atomic(stage / SUMMARY, lambda p: _write(p, text))


def _write(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def run_world(world: WorldLoop, *, start_timeout: float, say=print) -> None:
    """Announce, refuse if another world runs, wait for the agents, run to the end."""
    dt = world.sim.dt
    t_open = world.tr.clock()
    while world.tr.clock() - t_open < DISCOVERY_S:  # discovery: is another world there?
        world.publish_status()
        world.check_alone()
        time.sleep(dt)
    say(f"world: waiting for {int(world.ready().size)} agents on {world.topics.world}")
    while True:  # before the start: initial poses out, first commands in
        now = world.tr.clock()
        world.poll(now)
        world.check_alone()
        world.publish()
        if world.ready().size == 0 or now - t_open > start_timeout:
            break
        time.sleep(dt)
    world.start(world.tr.clock())
    say(f"world: started {world.sc.name} ({world.sim.duration:g} s)")
    while not world.finished():
        now = world.tr.clock()
        world.poll(now)
        n = world.due(now)
        if n > MAX_CATCH_UP:
            world.late_steps += n - MAX_CATCH_UP
            world.start_wall += (n - MAX_CATCH_UP) * dt  # fall behind rather than jump
            n = MAX_CATCH_UP
        for _ in range(max(n, 0)):
            world.step(now)
            if world.finished():
                break
        world.publish()
        wake = world.start_wall + (world.state.step + 1) * dt
        time.sleep(max(0.0, wake - world.tr.clock()))


def announce_end(world: WorldLoop, timeout: float = 3.0) -> None:
    """Publish ``finished`` until every agent has gone quiet (or ``timeout`` s)."""
    t_end = world.tr.clock()
    while world.tr.clock() - t_end < timeout:
        world.publish_status(finished=True)
        now = world.tr.clock()
        world.poll(now)
        if not (world.listened - world.cmd_wall < 0.5).any():
            break
        time.sleep(world.sim.dt)


def command() -> click.Command:
    @click.command(name="world")
    @click.argument("mission")
    @click.option(
        "--out",
        "out",
        required=True,
        callback=out_path,
        help="Output directory (summary.json, trajectory.nc, figure.png).",
    )
    @click.option(
        "--duration",
        type=click.FloatRange(min=0.0),
        default=None,
        help="Override the mission's duration [s].",
    )
    @click.option(
        "--max-age",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Mark an agent lost after this long without cmd_vel [s] (default: "
        "the mission's max_age, or 1 s).",
    )
    @click.option(
        "--start-timeout",
        type=click.FloatRange(min=0.0),
        default=START_TIMEOUT_S,
        show_default=True,
        help="Start without the agents that have not reported by then [s].",
    )
    @click.option("--overwrite", is_flag=True, help="Replace the run already in --out.")
    @click.option("--no-figure", is_flag=True, help="Do not draw figure.png.")
    @dds_options
    @handled
    def world(
        mission: str,
        out: Path,
        duration: float | None,
        max_age: float | None,
        start_timeout: float,
        overwrite: bool,
        no_figure: bool,
        **dds: Any,
    ) -> None:
        """Simulate MISSION's vehicles in real time for agent processes; write the run."""
        from ...output.io import check_output_dir, run_directory
        from ...sim.onboard import DEFAULT_MAX_AGE
        from ...sim.simulator import SimulationError
        from .transport import host_id

        sc = load(mission)
        topics = topics_from(dds)
        check_output_dir(out, overwrite)
        if duration is not None and 0 < duration < sc.dt:
            raise BadInput(f"--duration: {duration:g} is shorter than the time step {sc.dt:g}")
        comm = sc.communication
        if max_age is None:
            finite = comm is not None and math.isfinite(comm.max_age)
            max_age = comm.max_age if finite else DEFAULT_MAX_AGE
        say = (lambda s: None) if dds["quiet"] else (lambda s: click.echo(s, err=True))
        transport = open_from(dds)
        try:
            w = WorldLoop(
                sc, transport, topics, max_age=max_age, duration=duration, world_id=host_id()
            )
            try:
                run_world(w, start_timeout=start_timeout, say=say)
            except AnotherWorld as exc:
                raise BadInput(str(exc)) from None
            except SimulationError as exc:
                raise RunFailed(exc) from None
            announce_end(w)
            for s in w.silent:
                say(f"world: agent {s['agent']} lost at t = {s['time']:.2f} s ({s['why']})")
            result = w.result()
            with run_directory(out, overwrite=overwrite) as stage:
                write_run(w, result, stage, figure=not no_figure)
        finally:
            transport.close()
        click.echo(
            f"{sc.name}: final cost {result.cost[-1]:.6g} (initial "
            f"{result.cost[0]:.6g}), {result.steps} steps in real time -> {out}"
        )

    return world
