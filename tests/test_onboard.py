"""Onboard execution in one process: the agent's controller against the decentralised
simulator, its knowledge rules, the wire format against rosbags' ROS 2 type store, and a
world with agents over the in-memory transport (the processes over DDS:
tests/test_onboard_processes.py)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.onboard import Onboard, check_entries

SMALL = """
name = "small"
description = "three agents, two targets; agent 2 is the spare"
[domain]
bounds = [[-5.0, 5.0], [-5.0, 5.0]]
spacing = 0.1
[footprints.sensor]
shape = "gaussian"
sigma = 0.8
radius = 1.6
[[agents]]
footprint = "sensor"
positions = [[-2.5, 0.5], [2.5, -0.5], [0.0, 3.0]]
[[targets]]
footprint = "sensor"
positions = [[-2.0, 0.0], [2.0, 0.0]]
[controller]
law = "switching"
alpha = 2.0
[simulation]
dt = 0.05
duration = 6.0
"""


@pytest.fixture
def small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def _with_table(ob: Onboard, stamp, pos, head) -> Onboard:
    ob.stamp, ob.pos, ob.head = np.array(stamp, float), np.array(pos, float), np.array(head)
    ob.stamp[ob.agent] = -np.inf
    return ob


@pytest.mark.parametrize("name,steps", [("relay", 60), ("loss", 30), ("fig4a", 30)])
def test_onboard_command_is_the_decentralised_simulators(name, steps):
    """Agent K's onboard decision from K's table equals what the simulator computes for K
    (its InformedFields path), where that differs from the global-knowledge command."""
    sc = dfs.load_scenario(name)
    sim = dfs.Simulator(sc)
    st = sim.reset()
    for _ in range(steps):
        st, _ = sim.step(st)
    ev = sim.evaluate(st)
    tabs = st.extra.get("communication")
    agents = range(0, st.n_agents, max(1, st.n_agents // 12))
    for k in agents:
        ob = Onboard(sc, k, max_age=1e9)
        if tabs is not None:
            _with_table(ob, tabs.stamp[k], tabs.pos[k], tabs.head[k])
        else:
            _with_table(ob, np.full(st.n_agents, st.time), st.positions, st.headings)
        d = ob.decide(st.time, (*st.positions[k], st.headings[k]))
        np.testing.assert_allclose(d.velocity, ev.command[k], rtol=1e-12, atol=1e-12)
        assert d.mode == ev.mode[k]
    if tabs is not None:  # the test means something: the estimates are not the truth
        glob = dfs.Simulator(sc, communication=dfs.Communication()).evaluate(st)
        differ = np.abs(glob.command - ev.command).max(axis=1) > 1e-6
        assert differ[list(agents)].sum() >= len(agents) // 2


def test_an_agent_that_knows_nobody_acts_on_its_own_estimate(small):
    """Knowing nobody, agent 0's estimate leaves the others out: its command is the law's
    on a mission where it is alone (the others lost)."""
    sc = dfs.load_scenario(small)
    ob = Onboard(sc, 0)
    d = ob.decide(0.0, (-2.5, 0.5, 0.0))
    sim = dfs.Simulator(sc)
    alone = sim.lose_agents(sim.reset(), [1, 2])
    np.testing.assert_allclose(d.velocity, sim.evaluate(alone).command[0], rtol=1e-12)
    assert d.known == 0 and d.active


def test_hearing_range_freshness_and_forgetting(tmp_path):
    text = SMALL + '[communication]\nknowledge = "gossip"\nrange = 3.0\nmax_age = 0.5\n'
    p = tmp_path / "g.toml"
    p.write_text(text)
    sc = dfs.load_scenario(p)
    ob = Onboard(sc, 0)
    me = (-2.5, 0.5, 0.0)
    # agent 1 at 5 units: beyond the range, not heard
    assert not ob.hear(1, [[1, 2.5, -0.5, 0.0, 1.0]], me)
    assert ob.out_of_range == 1 and not np.isfinite(ob.stamp[1])
    # agent 2 within range relays what it knows of agent 1 (gossip)
    assert ob.hear(2, [[2, -1.0, 1.0, 0.1, 1.0], [1, 2.4, -0.4, 0.2, 0.9]], me)
    assert ob.stamp[2] == 1.0 and ob.stamp[1] == 0.9
    np.testing.assert_array_equal(ob.pos[1], [2.4, -0.4])
    # an older entry does not replace a fresher one; a fresher one does
    ob.hear(2, [[2, -1.0, 1.1, 0.1, 1.1], [1, 0.0, 0.0, 0.0, 0.5]], me)
    np.testing.assert_array_equal(ob.pos[1], [2.4, -0.4])
    assert ob.stamp[2] == 1.1
    # forgetting after max_age (0.5 s): agent 1's entry (0.9) goes at 1.5, agent 2's stays
    ob.forget(1.5)
    assert not np.isfinite(ob.stamp[1]) and ob.stamp[2] == 1.1
    # what it broadcasts: its own entry first, then its table
    msg = ob.message(1.5, me)
    np.testing.assert_array_equal(msg[0], [0, -2.5, 0.5, 0.0, 1.5])
    assert set(msg[1:, 0]) == {2}


@pytest.mark.parametrize(
    "entries,what",
    [
        ([[1, np.nan, 0.0, 0.0, 1.0]], "not finite"),
        ([[7, 0.0, 0.0, 0.0, 1.0]], "agent id"),
        ([[1.5, 0.0, 0.0, 0.0, 1.0]], "agent id"),
        ([[1, 0.0, 0.0, 0.0, 1.0], [1, 0.0, 0.0, 0.0, 1.0]], "twice"),
        ([[1, 0.0, 0.0, 0.0]], "rows of 5"),
    ],
)
def test_malformed_entries_are_refused(small, entries, what):
    ob = Onboard(dfs.load_scenario(small), 0)
    with pytest.raises(ValueError, match=what):
        ob.hear(1, entries, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="own entry"):
        ob.hear(2, [[1, 0.0, 0.0, 0.0, 1.0]], (0.0, 0.0, 0.0))
    assert np.isinf(ob.stamp).all()
    with pytest.raises(ValueError):
        check_entries(np.zeros((0, 5)), 3)


def test_events_are_mission_knowledge(tmp_path):
    """A mission event (agent 1 lost at t = 1) leaves agent 0's estimate at that time (its
    estimated cost J jumps to the simulator's), and the lost agent stops."""
    p = tmp_path / "e.toml"
    p.write_text(SMALL + "[[events]]\ntime = 1.0\nlose = [1]\n")
    sc = dfs.load_scenario(p)
    ob0, ob1 = Onboard(sc, 0), Onboard(sc, 1)
    full = np.zeros(3)
    _with_table(ob0, full + 0.9, sc.initial_positions, full)
    before = ob0.decide(0.95, (-2.5, 0.5, 0.0))
    after = ob0.decide(1.0, (-2.5, 0.5, 0.0))
    sim = dfs.Simulator(sc)
    st = sim.lose_agents(sim.reset(), [1])
    ev = sim.evaluate(st)
    assert after.cost == pytest.approx(ev.cost, rel=1e-12) and after.cost > 1.5 * before.cost
    np.testing.assert_allclose(after.velocity, ev.command[0], rtol=1e-12)
    assert not ob1.decide(1.0, (2.5, -0.5, 0.0)).active


# ------------------------------------------------------------------ wire format
def test_ros2_messages_decode_with_rosbags_to_the_values_sent():
    pytest.importorskip("cyclonedds", reason="the wire needs cyclonedds (dfswarm[onboard])")
    rb = pytest.importorskip("rosbags.typesys", reason="rosbags is the independent decoder")
    from dfswarm.apps.onboard import wire

    ts = rb.get_typestore(rb.Stores.ROS2_HUMBLE)
    tw = wire.twist((0.3, -0.4), 0.5, 0.25)
    d = ts.deserialize_cdr(tw.serialize(), "geometry_msgs/msg/Twist")
    c, s = math.cos(0.5), math.sin(0.5)
    assert (d.linear.x, d.linear.y, d.angular.z) == (tw.linear.x, tw.linear.y, 0.25)
    assert d.linear.x == pytest.approx(c * 0.3 - s * 0.4) and d.linear.y == pytest.approx(
        -s * 0.3 - c * 0.4
    )
    assert wire.velocity_of(tw, 0.5) == pytest.approx((0.3, -0.4, 0.25), abs=1e-15)
    od = wire.odometry(3, 12.25, (1.5, -2.0, 2.5), (0.1, 0.2))
    d = ts.deserialize_cdr(od.serialize(), "nav_msgs/msg/Odometry")
    assert (d.header.stamp.sec, d.header.stamp.nanosec, d.header.frame_id) == (12, 250000000, "map")
    assert d.child_frame_id == "agent_3/base_link"
    assert (d.pose.pose.position.x, d.pose.pose.position.y) == (1.5, -2.0)
    q = d.pose.pose.orientation
    assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) == pytest.approx(2.5, abs=1e-14)
    assert wire.pose_of(od) == pytest.approx((1.5, -2.0, 2.5), abs=1e-14)
    assert len(d.pose.covariance) == 36
    clk = wire.types().Clock(wire.stamp(3.5))
    assert ts.deserialize_cdr(clk.serialize(), "rosgraph_msgs/msg/Clock").clock.sec == 3


def test_the_swarms_schema_decodes_with_rosbags_from_its_documented_definition():
    pytest.importorskip("cyclonedds", reason="the wire needs cyclonedds (dfswarm[onboard])")
    rb = pytest.importorskip("rosbags.typesys", reason="rosbags is the independent decoder")
    from dfswarm.apps.onboard import wire

    ts = rb.get_typestore(rb.Stores.ROS2_HUMBLE)
    for name, text in wire.MSG_DEFINITIONS.items():
        ts.register(rb.get_types_from_msg(text, name))
    rows = np.array([[2, 1.0, -1.5, 0.25, 3.5], [0, -4.0, 4.0, -3.0, 3.25]])
    k = wire.knowledge(2, 1, 0.125, rows)
    d = ts.deserialize_cdr(k.serialize(), "dfswarm_msgs/msg/Knowledge")
    assert (d.version, d.sender, d.mode, d.cost) == (wire.SCHEMA_VERSION, 2, 1, 0.125)
    got = [(e.agent, e.x, e.y, e.heading, e.stamp) for e in d.entries]
    np.testing.assert_array_equal(got, rows)
    np.testing.assert_array_equal(wire.entries_of(k), rows)
    m = wire.types()
    st = m.WorldStatus(1, "h:1:2.5", "small", 100.5, 2.25, True, False, [1, 2, 0], 0.5)
    d = ts.deserialize_cdr(st.serialize(), "dfswarm_msgs/msg/WorldStatus")
    assert (d.world_id, d.mission, d.start_wall, d.time, d.running, d.finished) == (
        "h:1:2.5",
        "small",
        100.5,
        2.25,
        True,
        False,
    )
    assert list(d.status) == [1, 2, 0] and d.cost == 0.5
    k.version = 2
    with pytest.raises(ValueError, match="schema version 2"):
        wire.entries_of(k)


def test_undecodable_bytes_are_dropped_and_counted():
    pytest.importorskip("cyclonedds", reason="the wire needs cyclonedds (dfswarm[onboard])")
    from dfswarm.apps.onboard import wire
    from dfswarm.apps.onboard.transport import MemoryTransport

    a, b = MemoryTransport(), None
    b = MemoryTransport(a.bus)
    sub = b.subscribe("rt/x/dfswarm/knowledge", wire.types().Knowledge)
    good = wire.knowledge(1, 0, 0.0, np.array([[1, 0.0, 0.0, 0.0, 1.0]]))
    raw = good.serialize()
    a.publish_raw("rt/x/dfswarm/knowledge", raw[:11])  # cut inside the entries
    a.publish_raw("rt/x/dfswarm/knowledge", b"\x00\x01\x00\x00\xff\xff\xff\x7f")
    a.publish("rt/x/dfswarm/knowledge", good)
    got = sub.take()
    assert len(got) == 1 and got[0].sender == 1 and sub.malformed == 2


def test_topic_names_follow_ros2():
    from dfswarm.apps.onboard.wire import Topics

    t = Topics("swarm")
    assert t.cmd_vel_of(3) == "rt/swarm/agent_3/cmd_vel"
    assert t.odom_of(0) == "rt/swarm/agent_0/odom"
    assert t.knowledge == "rt/swarm/dfswarm/knowledge"
    assert Topics("", "/robot{k}/cmd_vel").cmd_vel_of(2) == "rt/robot2/cmd_vel"
    for bad in ("9ns", "a b", "a//b"):
        with pytest.raises(ValueError, match="namespace"):
            Topics(bad)
    with pytest.raises(ValueError, match="must contain"):
        Topics("s", "cmd_vel")


# ------------------------------------------------------------------ one process
class _Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _in_memory(path, delay: float = 0.0, duration: float | None = None):
    pytest.importorskip("cyclonedds", reason="the wire needs cyclonedds (dfswarm[onboard])")
    from dfswarm.apps.onboard.agent import AgentLoop
    from dfswarm.apps.onboard.transport import Delayed, MemoryTransport
    from dfswarm.apps.onboard.wire import Topics
    from dfswarm.apps.onboard.world import WorldLoop

    sc = dfs.load_scenario(path)
    clock = _Clock()
    hub = MemoryTransport(clock=clock)
    topics = Topics("mem")

    def tr():
        t = MemoryTransport(hub.bus, clock)
        return Delayed(t, delay) if delay else t

    world = WorldLoop(sc, tr(), topics, max_age=1.0, duration=duration, world_id="w:1:1")
    agents = [AgentLoop(Onboard(sc, k), tr(), topics, rate=10.0) for k in range(sc.n_agents)]
    for _ in range(10):  # before the start: poses out, first commands in
        world.publish()
        for a in agents:
            a.tick(clock())
        clock.t += 0.1
        world.poll(clock())
        if world.ready().size == 0:  # every agent has reported
            break
    assert world.ready().size == 0
    world.start(clock())
    while not world.finished():  # world at 20 Hz, agents at 10 Hz, on one clock
        clock.t += world.sim.dt
        world.poll(clock())
        for _ in range(world.due(clock())):
            world.step(clock())
        world.publish()
        if world.state.step % 2 == 0:
            for a in agents:
                a.tick(clock())
    return world, agents, world.result()


def test_world_and_agents_in_one_process_converge_like_the_simulator(small):
    _world, agents, res = _in_memory(small)
    sim = dfs.simulate(dfs.load_scenario(small))
    assert res.cost[0] == pytest.approx(sim.cost[0], rel=1e-12)
    assert res.cost[-1] < 1e-3 * res.cost[0]  # converged (the simulation: 2e-8 of J0)
    np.testing.assert_allclose(res.final_positions()[:2], sim.final_positions()[:2], atol=0.05)
    assert np.isfinite(np.asarray(res.extra["wall_time"])).all()
    assert all(a.stats.malformed == 0 and a.ob.heard > 0 for a in agents)
    # agent 2 ticks after agent 0 at each instant: it holds agent 0's pose of this instant
    a = agents[2]
    assert a.mission_time(a.tr.clock()) - a.ob.stamp[0] == pytest.approx(0.0, abs=1e-9)


def test_added_delay_holds_messages_and_the_swarm_still_converges(small):
    _world, agents, res = _in_memory(small, delay=0.05)
    assert res.cost[-1] < 1e-3 * res.cost[0]
    # the delay hook held each message 50 ms: the pose agent 2 holds of agent 0 is 50 ms old
    # or more (without the hook, the same instant's: the test above)
    a = agents[2]
    assert a.mission_time(a.tr.clock()) - a.ob.stamp[0] >= 0.05 - 1e-9


# ------------------------------------------------------------------ CLI
def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "dfswarm", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.slow
def test_bad_input_is_one_line_and_exit_2(small, tmp_path):
    r = _cli("agent", str(small), "--id", "7", "--quiet")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--id" in r.stderr and "3 agents" in r.stderr
    r = _cli("fly", str(small), "--agents", "0,9", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "--agents" in r.stderr and r.stderr.count("\n") == 1
    r = _cli("world", str(small), "--out", str(tmp_path / "o"), "--namespace", "9x")
    assert r.returncode == 2 and "namespace" in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


PAIR = """
name = "pair"
description = "agent 0 heads for the target that agent 1 holds (it needs two)"
[domain]
bounds = [[-5.0, 5.0], [-5.0, 5.0]]
spacing = 0.1
[footprints.sensor]
shape = "gaussian"
sigma = 0.8
radius = 1.6
[footprints.need]
shape = "gaussian"
amplitude = 2.0
sigma = 0.8
radius = 1.6
[[agents]]
footprint = "sensor"
max_speed = 2.0
positions = [[-1.02, 0.0], [0.0, 0.0]]
[[targets]]
footprint = "need"
positions = [[0.0, 0.0]]
[controller]
law = "gradient"
alpha = 20.0
[simulation]
dt = 0.05
duration = 1.0
"""


def test_the_missions_safety_filter_runs_onboard_with_the_others_held_still(tmp_path):
    """Agent 0's law drives it into agent 1 (which holds the target); onboard, the mission's
    safety filter keeps the separation at the next step, agent 1 taken as still."""
    free, safe = tmp_path / "free.toml", tmp_path / "safe.toml"
    free.write_text(PAIR)
    safe.write_text(PAIR + "[safety]\nmin_separation = 1.0\n")
    p = np.array([[-1.02, 0.0], [0.0, 0.0]])

    def step(path):
        ob = _with_table(Onboard(dfs.load_scenario(path), 0), [0.0, 0.0], p, [0.0, 0.0])
        d = ob.decide(0.0, (-1.02, 0.0, 0.0))
        u = np.clip(np.hypot(*d.velocity), 0, 2.0) / max(np.hypot(*d.velocity), 1e-12)
        return np.hypot(*(p[0] + 0.05 * u * np.array(d.velocity) - p[1]))

    assert step(free) < 1.0 - 1e-3  # the law alone breaks the separation in one step
    assert step(safe) >= 1.0 - 1e-9


def test_an_agent_drives_a_real_vehicle_without_a_world(small):
    """No world: the test is the vehicle (the ROS 2 robot's side). It publishes odom, turns
    the body-frame cmd_vel into motion, and the agent, started with its own t0, brings it to
    its target and stops at the mission's end."""
    pytest.importorskip("cyclonedds", reason="the wire needs cyclonedds (dfswarm[onboard])")
    from dfswarm.apps.onboard import wire
    from dfswarm.apps.onboard.agent import AgentLoop
    from dfswarm.apps.onboard.transport import MemoryTransport

    sc = dfs.load_scenario(small)
    clock = _Clock()
    robot = MemoryTransport(clock=clock)
    topics = wire.Topics("", "/robot{k}/cmd_vel", "/robot{k}/odom")  # the robot's own names
    cmd = robot.subscribe("rt/robot1/cmd_vel", wire.types().Twist)
    loop = AgentLoop(Onboard(sc, 1), MemoryTransport(robot.bus, clock), topics, 10.0, clock())
    x, y, th, vel, w = 2.5, -0.5, 0.3, (0.0, 0.0), 0.0  # a heading: the body frame matters
    ticks = 0
    while True:
        robot.publish("rt/robot1/odom", wire.odometry(1, clock() - 1000.0, (x, y, th), vel))
        if not loop.tick(clock()):
            break
        for tw in cmd.take():
            vx, vy, w = wire.velocity_of(tw, th)
            vel = (vx, vy)
        x, y, th = x + 0.1 * vel[0], y + 0.1 * vel[1], th + 0.1 * w
        clock.t += 0.1
        ticks += 1
    assert ticks == pytest.approx(sc.duration / 0.1, abs=1)
    assert np.hypot(x - 2.0, y - 0.0) < 0.05  # on its target
    last = cmd.take()[-1]  # the zero command it sends as it stops
    assert (last.linear.x, last.linear.y, last.angular.z) == (0.0, 0.0, 0.0)
