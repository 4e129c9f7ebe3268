"""``dfswarm agent MISSION --id K``: agent K's onboard controller, in real time.

At a fixed wall-clock rate it reads its pose (``odom``), merges what the others broadcast
(``dfswarm/knowledge``), decides with :class:`dfswarm.sim.onboard.Onboard` (the simulator's
own law, knowledge and safety code) and publishes its command (``cmd_vel``). Mission time
is wall-clock time since the mission's start, ``--t0`` or the world's (``dfswarm/world``).
It keeps going when neighbours vanish (forgotten after ``max_age``) and when messages are
lost; it holds still while its own pose is older than ``max_age``. It stops at the mission's
end (the world's ``finished``, or its duration), on Ctrl-C or SIGTERM, sending a zero
command, and writes its timing and message counts (``--stats FILE``, JSON).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import click
import numpy as np

from ...sim.state import LOST
from ..common import BadInput, handled, load
from . import wire
from .options import dds_options, open_from, topics_from

START_WAIT_S = 120.0  # how long an agent waits for its pose and the mission's start


@dataclass
class AgentStats:
    """What an agent measured: tick times (wall s), messages heard and dropped."""

    ticks: list[float] = field(default_factory=list)  # from the mission's start on
    late: int = 0  # ticks whose start missed their slot by more than a period
    malformed: int = 0  # messages dropped (undecodable or invalid content)
    no_pose: int = 0  # ticks with no fresh pose (held still)
    published: int = 0  # knowledge broadcasts
    cpu_ticking: float = 0.0  # CPU time (s) from the first tick to the last
    cpu0: float | None = None

    def periods(self) -> np.ndarray:
        return np.diff(np.asarray(self.ticks))


class AgentLoop:
    """One agent on a transport: :meth:`tick` once per control period (a test may call it
    directly, with an in-memory transport)."""

    def __init__(
        self,
        onboard: Any,
        transport: Any,
        topics: wire.Topics,
        rate: float,
        t0: float | None = None,
    ) -> None:
        m = wire.types()
        self.ob, self.tr, self.topics, self.rate = onboard, transport, topics, float(rate)
        k = onboard.agent
        self.k = k
        self.odom = transport.subscribe(topics.odom_of(k), m.Odometry)
        self.know = transport.subscribe(
            topics.knowledge, m.Knowledge, depth=wire.KNOWLEDGE_DEPTH * onboard.n_agents
        )
        self.world = transport.subscribe(topics.world, m.WorldStatus)
        self.cmd_topic = topics.cmd_vel_of(k)
        self.t0 = t0
        self.finished = False
        self.pose: tuple[float, float, float] | None = None
        self.velocity = (0.0, 0.0)
        self.pose_wall = -math.inf
        self.every = onboard.broadcasts_every(rate)
        self.n = 0
        self.decision: Any = None
        self.stats = AgentStats()

    def _poll(self, now: float) -> None:
        for msg in self.odom.take():
            try:
                pose = wire.pose_of(msg)
                tw = wire.velocity_of(msg.twist.twist, pose[2])
            except ValueError:
                self.stats.malformed += 1
                continue
            self.pose, self.velocity, self.pose_wall = pose, tw[:2], now
        for st in self.world.take():
            if int(st.version) != wire.SCHEMA_VERSION:
                self.stats.malformed += 1
                continue
            if st.start_wall > 0 and self.t0 is None:
                self.t0 = float(st.start_wall)
            lost = self.k < len(st.status) and int(st.status[self.k]) == LOST and st.running
            self.finished = self.finished or bool(st.finished) or lost
        if self.pose is None:
            self.know.take()  # nothing to measure ranges from yet
            return
        for msg in self.know.take():
            try:
                self.ob.hear(int(msg.sender), wire.entries_of(msg), self.pose)
            except ValueError:
                self.stats.malformed += 1

    def mission_time(self, now: float) -> float | None:
        return None if self.t0 is None else now - self.t0

    def tick(self, now: float) -> bool:
        """One control period at wall time ``now``; False once the mission is over."""
        start = time.perf_counter()
        self._poll(now)
        t = self.mission_time(now)
        if t is not None and t >= 0:  # the control periods: from the mission's start
            self.stats.ticks.append(start)
            cpu = time.process_time()
            if self.stats.cpu0 is None:
                self.stats.cpu0 = cpu
            self.stats.cpu_ticking = cpu - self.stats.cpu0
        done = self.finished or (t is not None and t >= self.ob.duration)
        fresh = self.pose is not None and now - self.pose_wall <= self.ob.comm.max_age
        if self.pose is None:
            return not done
        if not fresh:
            self.stats.no_pose += 1
        u: tuple[float, float] = (0.0, 0.0)
        turn, mode, cost = 0.0, -1, math.nan
        if t is not None and t >= 0 and fresh and not done:
            d = self.ob.decide(t, self.pose, self.velocity)
            self.decision = d
            u, turn, mode, cost = d.velocity, d.turn, d.mode, d.cost
            if not d.active:
                done = True
                u, turn = (0.0, 0.0), 0.0
        self.tr.publish(self.cmd_topic, wire.twist(u, self.pose[2], turn))
        if self.n % self.every == 0 and not done:
            stamp = max(0.0, t if t is not None else 0.0)
            rows = self.ob.message(stamp, self.pose)
            cost = cost if math.isfinite(cost) else 0.0
            self.tr.publish(self.topics.knowledge, wire.knowledge(self.k, mode, cost, rows))
            self.stats.published += 1
        self.n += 1
        return not done

    def summary(self) -> dict[str, Any]:
        p = self.stats.periods()
        nominal = 1.0 / self.rate

        def q(x: float) -> float | None:
            return float(np.quantile(p, x)) if p.size else None

        return {
            "agent": self.k,
            "rate_hz": self.rate,
            "ticks": len(self.stats.ticks),
            "period_nominal_s": nominal,
            "period_p50_s": q(0.5),
            "period_p99_s": q(0.99),
            "period_max_s": float(p.max()) if p.size else None,
            "late_ticks": self.stats.late,
            "heard": int(self.ob.heard),
            "out_of_range": int(self.ob.out_of_range),
            "malformed": self.stats.malformed
            + self.odom.malformed
            + self.know.malformed
            + self.world.malformed,
            "no_pose_ticks": self.stats.no_pose,
            "broadcasts": self.stats.published,
            "known_at_end": int(np.isfinite(self.ob.stamp).sum()),
            "cpu_s": time.process_time(),  # this process's CPU time, start-up included
            "cpu_ticking_s": self.stats.cpu_ticking,
            "wall_ticking_s": self.stats.ticks[-1] - self.stats.ticks[0] if p.size else 0.0,
        }

    def stop(self) -> None:
        """A zero command, so that a vehicle does not keep the last one."""
        if self.pose is not None:
            self.tr.publish(self.cmd_topic, wire.twist((0.0, 0.0), self.pose[2], 0.0))


def run_agent(loop: AgentLoop, wait: float = START_WAIT_S, say=print) -> None:
    """Tick ``loop`` at its rate until the mission ends (or Ctrl-C / SIGTERM). Ticks keep
    their slots (start + k·period); a tick that misses its slot by more than a period skips
    to the next free one (counted as late)."""
    period = 1.0 / loop.rate
    start = time.perf_counter()
    wall0 = loop.tr.clock()
    slot = 0
    waited = False
    try:
        while True:
            now = loop.tr.clock()
            if not loop.tick(now):
                break
            if loop.pose is None or loop.t0 is None:
                if not waited:
                    what = "its pose" if loop.pose is None else "the mission's start"
                    say(f"agent {loop.k}: waiting for {what}")
                    waited = True
                if now - wall0 > wait:
                    raise BadInput(
                        f"agent {loop.k}: no pose or start after {wait:g} s "
                        f"(is a world running on {loop.topics.world}?)"
                    )
            slot += 1
            target = start + slot * period
            lag = time.perf_counter() - target
            if lag > period and loop.stats.ticks:
                loop.stats.late += 1
                slot += int(lag // period)
                target = start + slot * period
            time.sleep(max(0.0, target - time.perf_counter()))
    finally:
        loop.stop()


def _write(path: Any, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def warm_up(ob: Any, scenario: Any) -> None:
    """Decide once alone, once knowing every agent at its initial pose and once more with
    every pose moved by half a cell (each compiles or loads its kernels: the last one those of
    an incremental step, which a real tick takes next), then forget: the first real tick runs
    at speed. (Without the third, the incremental step compiled on the first real tick, a
    stall of one to two seconds with an empty compilation cache.)"""
    p = np.asarray(scenario.initial_positions, float)
    k = ob.agent
    if k >= len(p):
        return
    own = (float(p[k, 0]), float(p[k, 1]), float(scenario.initial_headings[k]))
    ob.decide(0.0, own)
    n0 = len(p)
    ob.stamp[:n0], ob.pos[:n0], ob.head[:n0] = 0.0, p, scenario.initial_headings
    ob.stamp[k] = -np.inf
    ob.decide(0.0, own)
    nudge = 0.5 * min(scenario.grid.dx, scenario.grid.dy)
    ob.pos[:n0] = scenario.grid.clip(p + nudge)
    ob.decide(0.0, (float(ob.pos[k, 0]), float(ob.pos[k, 1]), own[2]))
    ob.stamp[:] = -np.inf


def command() -> click.Command:
    @click.command(name="agent")
    @click.argument("mission")
    @click.option(
        "--id",
        "agent",
        type=click.IntRange(min=0),
        required=True,
        help="Which agent (0-based, in the mission's order).",
    )
    @click.option(
        "--rate",
        type=click.FloatRange(min=0.1, max=1000.0),
        default=10.0,
        show_default=True,
        help="Control rate [Hz] (wall clock).",
    )
    @click.option(
        "--max-age",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Forget a silent agent after this long [s] (default: the mission's max_age, or 1 s).",
    )
    @click.option(
        "--t0",
        type=float,
        default=None,
        help="Wall-clock time (Unix s) of mission time 0 (default: the world's).",
    )
    @click.option(
        "--wait",
        type=click.FloatRange(min=0.0),
        default=START_WAIT_S,
        show_default=True,
        help="Give up after this long without pose or start [s].",
    )
    @click.option(
        "--stats",
        type=click.Path(dir_okay=False),
        default=None,
        help="Write the agent's timing and message counts here (JSON).",
    )
    @dds_options
    @handled
    def agent(
        mission: str,
        agent: int,
        rate: float,
        max_age: float | None,
        t0: float | None,
        wait: float,
        stats: str | None,
        **dds: Any,
    ) -> None:
        """Run agent --id's controller for MISSION in real time over DDS (ROS 2's wire)."""
        from ...output.io import write_atomic
        from ...sim.onboard import Onboard

        sc = load(mission)
        topics = topics_from(dds)
        try:
            ob = Onboard(sc, agent, max_age=max_age)
        except ValueError as exc:
            raise BadInput(f"--id: {exc}") from None
        # the first decision compiles or loads the kernels: before the clock matters
        warm_up(ob, sc)
        transport = open_from(dds)
        loop = AgentLoop(ob, transport, topics, rate, t0)
        say = (lambda s: None) if dds["quiet"] else (lambda s: click.echo(s, err=True))
        try:
            run_agent(loop, wait, say)
        except KeyboardInterrupt:
            pass
        finally:
            out = loop.summary()
            if stats is not None:
                text = json.dumps(out, allow_nan=False)
                write_atomic(stats, lambda p: _write(p, text + "\n"))
            transport.close()
        p99 = out["period_p99_s"]
        say(
            f"agent {agent}: {out['ticks']} ticks, period p99 "
            f"{'-' if p99 is None else f'{1e3 * p99:.1f} ms'}, heard {out['heard']}, "
            f"dropped {out['malformed']} malformed"
        )
        sys.stdout.flush()

    return agent
