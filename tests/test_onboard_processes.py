"""Onboard execution for real: a world and agent processes over Cyclone DDS on loopback,
faulted for real (kill -9, 20 % packet loss by iptables in a network namespace made here,
50 ms delay by the transport's hook: this machine's kernel has no netem).

Every test uses this run's own DDS domain and a namespace of its own; every process it
starts is stopped by its pid. No traffic leaves the machine: the DDS configuration is the
loopback-only default (interface lo, no multicast, peers on 127.0.0.1), and the loss test's
processes live in a namespace whose only interface is its own loopback.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="onboard execution needs cyclonedds (dfswarm[onboard])")
rb = pytest.importorskip("rosbags.typesys", reason="rosbags is the independent decoder")

import dfswarm as dfs  # noqa: E402
from dfswarm.apps.onboard import wire  # noqa: E402
from dfswarm.apps.onboard.transport import DdsTransport  # noqa: E402
from dfswarm.apps.onboard.wire import Topics  # noqa: E402
from dfswarm.output.io import load_trajectory  # noqa: E402
from test_onboard import SMALL  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.realtime]
DOMAIN = 1 + os.getpid() % 229  # this test run's domain (ports stay below 65536)
CONVERGED = 1e-2  # the bound: final J below 1 % of J(0) (the simulation reaches 2e-8)


@pytest.fixture(scope="module")
def observer():
    """This test process on the domain (it reads and injects messages)."""
    t = DdsTransport(DOMAIN)
    yield t
    t.close()


@pytest.fixture
def procs():
    """Processes started by a test; any still running at its end is stopped by its pid."""
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
        p.wait()


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    p = tmp_path_factory.mktemp("onboard") / "small.toml"
    p.write_text(SMALL.replace("duration = 6.0", "duration = 10.0"))
    sc = dfs.load_scenario(p)
    from dfswarm.sim.onboard import Onboard

    Onboard(sc, 0).decide(0.0, (-2.5, 0.5, 0.0))  # compile (or load) the kernels once
    return p


_count = [0]


def _ns(tag: str) -> str:
    _count[0] += 1
    return f"t{os.getpid()}_{tag}{_count[0]}"


def _start(procs, *args, prefix=()):
    p = subprocess.Popen(
        [*prefix, sys.executable, "-m", "dfswarm", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(p)
    return p


def _dds(ns: str) -> list[str]:
    return ["--domain", str(DOMAIN), "--namespace", ns]


def _wait_status(sub, until, timeout=120.0, drain=()):
    """The first world status for which ``until`` holds (an event awaited, not a sleep);
    meanwhile the readers ``drain`` keep what they catch."""
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        for d in drain:
            d.take()
        for st in sub.take():
            if until(st):
                return st
        time.sleep(0.02)
    raise AssertionError("the awaited world status never came")


def _wait_exit(p, timeout=180.0, drain=()):
    """Wait for process ``p`` to end, the readers ``drain`` catching what goes by."""
    t = time.monotonic()
    while p.poll() is None and time.monotonic() - t < timeout:
        for d in drain:
            d.take()
        time.sleep(0.02)
    for d in drain:
        d.take()


def _finish(p, timeout=180.0):
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def _swarm(procs, mission, ns, out, *extra_agent, world_args=(), agents=(0, 1, 2), stats=None):
    w = _start(
        procs, "world", str(mission), "--out", str(out), "--no-figure", *world_args, *_dds(ns)
    )
    ags = {}
    for k in agents:
        st = [] if stats is None else ["--stats", str(stats / f"agent_{k}.json")]
        ags[k] = _start(procs, "agent", str(mission), "--id", str(k), *extra_agent, *st, *_dds(ns))
    return w, ags


def test_processes_over_dds_faults_and_the_wire_decoded_by_rosbags(
    procs, observer, mission, tmp_path
):
    """World + three agents to the end. Agent 0 is killed with SIGKILL at t = 2.5 s: the world
    loses it after max_age (1.5 s) and the spare (agent 2) covers its target. Malformed
    messages are dropped and counted, nothing crashes. Every ROS 2 message the processes
    publish, caught on the wire, decodes with rosbags to the values sent (odom: the world's
    recorded poses, to the bit)."""
    ns = _ns("run")
    topics = Topics(ns)
    m = wire.types()
    subs = {
        "odom": [observer.subscribe(topics.odom_of(k), m.Odometry) for k in range(3)],
        "cmd": [observer.subscribe(topics.cmd_vel_of(k), m.Twist) for k in range(3)],
        "know": [observer.subscribe(topics.knowledge, m.Knowledge, depth=30)],
        "clock": [observer.subscribe(topics.clock, m.Clock)],
    }
    status = observer.subscribe(topics.world, m.WorldStatus)
    for group in subs.values():
        for s in group:
            s.raw = []
    status.raw = []
    w, ags = _swarm(
        procs,
        mission,
        ns,
        tmp_path / "run",
        "--max-age",
        "1.5",
        world_args=("--max-age", "1.5"),
        stats=tmp_path,
    )
    caught = [x for group in subs.values() for x in group]
    _wait_status(status, lambda s: s.running and s.time > 1.0, drain=caught)
    bad = [
        wire.knowledge(1, 0, 0.0, np.array([[1, np.nan, 0.0, 0.0, 2.0]])),
        wire.knowledge(9, 0, 0.0, np.array([[9, 0.0, 0.0, 0.0, 2.0]])),
        m.Knowledge(7, 1, 0, 0.0, [m.PoseEntry(1, 0.0, 0.0, 0.0, 2.0)]),
    ]
    nan_twist = m.Twist(m.Vector3(math.nan, 0, 0), m.Vector3(0, 0, 0))
    # sent again at ten world steps, mission time 1.0 to 2.5 s, so that a reader that matched
    # the observer late (DDS discovery) still gets some of them
    for k in range(10):
        for b in bad:
            observer.publish(topics.knowledge, b)
        observer.publish(topics.cmd_vel_of(1), nan_twist)
        t_next = 1.0 + 0.15 * (k + 1)
        _wait_status(status, lambda s, t=t_next: s.running and s.time > t, drain=caught)
    os.kill(ags[0].pid, signal.SIGKILL)
    killed = time.time()
    assert ags[0].wait(timeout=10) == -signal.SIGKILL
    _wait_exit(w, drain=[*caught, status])
    rc, _out, err = _finish(w)
    assert rc == 0, err
    for k in (1, 2):
        assert _finish(ags[k])[0] == 0, f"agent {k}"
    summ = json.loads((tmp_path / "run" / "summary.json").read_text())
    # no agent stalls as long as the world waits for it (max_age): kernels compiled on a real
    # tick once stalled both agents 2.1-2.5 s with an empty compilation cache
    stats = [json.loads((tmp_path / f"agent_{k}.json").read_text()) for k in (1, 2)]
    assert all(s["period_max_s"] < 1.5 for s in stats), [s["period_max_s"] for s in stats]
    # the kill: lost after max_age (1.5 s), its target covered again by the spare
    lost = summ["onboard"]["lost_silent"]
    assert [x["agent"] for x in lost] == [0]
    after = lost[0]["wall_time"] - killed
    # max_age after its last command (sent at most one period, 0.1 s, before the kill), plus
    # the world's steps and stalls
    assert 1.5 - 0.15 <= after <= 1.5 + 1.5, after
    res = load_trajectory(tmp_path / "run")
    st_ = res["status"].values
    assert st_[-1, 0] == 2 and (st_[-1, 1:] == 1).all()
    cost = res["cost"].values
    i_lost = int(np.argmax(st_[:, 0] == 2))
    assert cost[i_lost + 1] > 0.2 * cost[0]  # its target uncovered
    assert cost[-1] < CONVERGED * cost[i_lost + 1], (cost[i_lost + 1], cost[-1])
    spare = res["positions"].values[-1, 2]
    assert np.hypot(*(spare - (-2.0, 0.0))) < 0.2
    wall = res["wall_time"].values  # each sample's wall-clock time: mission time, in real time
    assert np.all(np.diff(wall) >= 0)
    lag = wall - summ["onboard"]["start_wall_time"] - res["time"].values
    assert np.median(np.abs(lag)) < 0.1, np.median(np.abs(lag))
    # malformed messages: dropped, counted, survived
    assert summ["onboard"]["malformed_dropped"] >= 1  # the NaN cmd_vel
    assert all(s["malformed"] >= 1 for s in stats)  # the bad knowledge messages
    # the wire, decoded by rosbags
    ts = rb.get_typestore(rb.Stores.ROS2_HUMBLE)
    for name, text in wire.MSG_DEFINITIONS.items():
        ts.register(rb.get_types_from_msg(text, name))
    kinds = {
        "odom": ("nav_msgs/msg/Odometry", m.Odometry),
        "cmd": ("geometry_msgs/msg/Twist", m.Twist),
        "know": ("dfswarm_msgs/msg/Knowledge", m.Knowledge),
        "clock": ("rosgraph_msgs/msg/Clock", m.Clock),
    }
    times = res["time"].values
    pos = res["positions"].values
    checked = 0
    for key, group in subs.items():
        ros_type, ours = kinds[key]
        for k, s in enumerate(group):
            assert s.raw, f"no {key} message caught"
            for raw in s.raw:
                d = ts.deserialize_cdr(raw, ros_type)
                mine = ours.deserialize(raw)
                if key == "odom":
                    t = d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec
                    i = int(np.argmin(np.abs(times - t)))
                    assert abs(times[i] - t) < 1e-6
                    p = d.pose.pose.position
                    assert (p.x, p.y) == (pos[i, k, 0], pos[i, k, 1])  # to the bit
                    assert (p.x, p.y) == (mine.pose.pose.position.x, mine.pose.pose.position.y)
                elif key == "cmd":
                    assert (d.linear.x, d.linear.y, d.angular.z) == (
                        mine.linear.x,
                        mine.linear.y,
                        mine.angular.z,
                    ) or math.isnan(d.linear.x)
                elif key == "know":
                    got = [(e.agent, e.x, e.y, e.heading, e.stamp) for e in d.entries]
                    want = [(e.agent, e.x, e.y, e.heading, e.stamp) for e in mine.entries]
                    assert (d.version, d.sender, d.mode) == (mine.version, mine.sender, mine.mode)
                    np.testing.assert_array_equal(got, want)
                elif key == "clock":
                    assert (d.clock.sec, d.clock.nanosec) == (mine.clock.sec, mine.clock.nanosec)
                checked += 1
    for raw in status.raw:
        d = ts.deserialize_cdr(raw, "dfswarm_msgs/msg/WorldStatus")
        mine = m.WorldStatus.deserialize(raw)
        assert (d.world_id, d.time, d.cost, list(d.status)) == (
            mine.world_id,
            mine.time,
            mine.cost,
            list(mine.status),
        )
    assert checked > 100


def _netns_tools() -> str | None:
    if os.geteuid() != 0:
        return "not root: no network namespace can be made"
    for tool in ("ip", "iptables"):
        if shutil.which(tool) is None:
            return f"no {tool} on this machine (.ci/run installs iptables as root)"
    return None


@pytest.mark.skipif(_netns_tools() is not None, reason=str(_netns_tools()))
def test_twenty_percent_loss_by_iptables_and_50_ms_delay_still_converge(mission, tmp_path, procs):
    ns_name = f"dfsw{os.getpid()}"

    def ip(*args, check=True):
        return subprocess.run(["ip", *args], check=check, capture_output=True, text=True)

    ip("netns", "add", ns_name)
    try:
        ip("netns", "exec", ns_name, "ip", "link", "set", "lo", "up")
        rule = [
            "-A",
            "INPUT",
            "-i",
            "lo",
            "-m",
            "statistic",
            "--mode",
            "random",
            "--probability",
            "0.2",
            "-j",
            "DROP",
        ]
        ip("netns", "exec", ns_name, "iptables", *rule)
        ip("netns", "exec", ns_name, "iptables", "-A", "INPUT", "-i", "lo", "-j", "ACCEPT")
        fly = _start(
            procs,
            "fly",
            str(mission),
            "--out",
            str(tmp_path / "run"),
            "--no-figure",
            "--added-delay",
            "0.05",
            "--max-age",  # 3 s: what is tested is the network's loss, not the machine's load
            "3",
            "--agent-stats",
            str(tmp_path / "st"),
            *_dds(_ns("loss")),
            prefix=("ip", "netns", "exec", ns_name),
        )
        rc, _out, err = _finish(fly)
        assert rc == 0, err
        counts = ip("netns", "exec", ns_name, "iptables", "-L", "INPUT", "-v", "-x", "-n").stdout
        rows = [ln.split() for ln in counts.splitlines() if ln.strip()[:1].isdigit()]
        dropped, accepted = int(rows[0][0]), int(rows[1][0])
    finally:
        ip("netns", "del", ns_name, check=False)
    assert dropped > 100 and 0.15 < dropped / (dropped + accepted) < 0.25
    cost = load_trajectory(tmp_path / "run")["cost"].values
    summ = json.loads((tmp_path / "run" / "summary.json").read_text())["onboard"]
    assert cost[-1] < CONVERGED * cost[0], (cost[0], cost[-1], summ, err)
    stats = [json.loads(f.read_text()) for f in sorted((tmp_path / "st").glob("agent_*.json"))]
    assert len(stats) == 3 and all(s["heard"] > 0 for s in stats)


def test_a_second_world_is_refused_and_ctrl_c_stops_every_process(
    procs, observer, mission, tmp_path
):
    ns = _ns("two")
    status = observer.subscribe(Topics(ns).world, wire.types().WorldStatus)
    fly = _start(
        procs, "fly", str(mission), "--out", str(tmp_path / "run"), "--no-figure", *_dds(ns)
    )
    _wait_status(status, lambda s: s.running)
    second = _start(procs, "world", str(mission), "--out", str(tmp_path / "run2"), *_dds(ns))
    rc, _out, err = _finish(second, timeout=60)
    assert rc == 2 and "another world" in err and err.count("\n") == 1, err
    assert not (tmp_path / "run2").exists()
    os.kill(fly.pid, signal.SIGINT)
    rc, _out, err = _finish(fly, timeout=60)
    assert rc == 130, err
    first = next(ln for ln in err.splitlines() if ln.startswith("fly: world (pid"))
    pids = [int(x.split(")")[0]) for x in first.split("(pid ")[1:]]
    assert len(pids) == 4
    for pid in pids:  # each child stopped and reaped by fly before it exited
        assert not Path(f"/proc/{pid}").exists(), pid


def _assert_stops_not_blocked(pid: int) -> None:
    """SIGINT and SIGTERM are not in the process's blocked mask (/proc/PID/status SigBlk)."""
    line = next(ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines()
                if ln.startswith("SigBlk:"))  # fmt: skip
    blocked = int(line.split()[1], 16)
    for sig in (signal.SIGINT, signal.SIGTERM):
        assert not blocked >> (sig - 1) & 1, (pid, sig, line)


def _children(pid: int) -> set[int]:
    """The pids whose parent is ``pid`` (from /proc/*/stat: field 4 is the parent)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the process ended meanwhile
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


@pytest.mark.parametrize("restart", [True, False], ids=["restart", "no-restart"])
def test_fly_reports_a_crashed_agent_and_restarts_it_when_asked(
    procs, observer, mission, tmp_path, restart
):
    """kill -9 of one agent under ``fly``: one line names it, its pid and its status; with
    ``--restart`` a new agent process takes its place, without it none does; Ctrl-C then stops
    every child, a restarted one too."""
    import queue
    import re
    import threading

    ns = _ns("crash")
    status = observer.subscribe(Topics(ns).world, wire.types().WorldStatus)
    again = ["--restart"] if restart else []
    fly = _start(procs, "fly", str(mission), "--out", str(tmp_path / "run"), "--no-figure",
                 *again, *_dds(ns))  # fmt: skip
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(ln) for ln in fly.stderr], daemon=True)
    reader.start()

    def next_line(starting: str, timeout: float = 60.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                ln = lines.get(timeout=max(0.01, end - time.monotonic())).rstrip("\n")
            except queue.Empty:
                break
            if ln.startswith(starting):
                return ln
        raise AssertionError(f"fly never printed a line starting {starting!r}")

    first = next_line("fly: world (pid")
    pids = {name: int(pid) for name, pid in re.findall(r"(world|agent \d+) \(pid (\d+)\)", first)}
    assert set(pids) == {"world", "agent 0", "agent 1", "agent 2"}, first
    for pid in pids.values():  # fly holds Ctrl-C and SIGTERM while it spawns: not its children
        _assert_stops_not_blocked(pid)
    _wait_status(status, lambda s: s.running)
    os.kill(pids["agent 1"], signal.SIGKILL)
    line = next_line("fly: agent 1")
    then = "restarting it" if restart else "not restarted"
    assert line == f"fly: agent 1 (pid {pids['agent 1']}) exited with status -9; {then}"
    end = time.monotonic() + (30.0 if restart else 0.0)
    while len(kids := _children(fly.pid)) < 4 and time.monotonic() < end:
        time.sleep(0.05)
    assert pids["agent 1"] not in kids and len(kids) == (4 if restart else 3), (kids, pids)
    for pid in kids - set(pids.values()):  # the restarted agent
        _assert_stops_not_blocked(pid)
    assert fly.poll() is None
    os.kill(fly.pid, signal.SIGINT)
    assert fly.wait(timeout=60) == 130
    for pid in kids:  # the restarted agent too: stopped and reaped by fly
        assert not Path(f"/proc/{pid}").exists(), pid
