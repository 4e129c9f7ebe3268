"""The safety filter: separation and keep-out zones hold at every recorded step, the targets
are still covered, the filter leaves safe commands alone, deadlocks are reported, and bad
[safety] / [[obstacles]] input is refused."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.path import Path as MplPath
from scipy.spatial.distance import pdist

import dfswarm as dfs
from dfswarm.apps.cli import main
from dfswarm.core.zones import DiskZone, PolygonZone
from dfswarm.sim.safety import SafetyConfig, SafetyFilter


def _smallest_distance(res) -> float:
    return min(pdist(p[s == 1]).min() for p, s in zip(res.positions, res.status, strict=True))


@pytest.fixture(scope="module")
def crowd():
    sc = dfs.load_scenario("safety")  # 100 agents, three targets, two zones on their way
    return sc, dfs.simulate(sc)


@pytest.mark.slow
def test_crowd_keeps_separation_and_zones_and_covers_the_targets(crowd):
    sc, res = crowd
    d = sc.safety.min_separation
    assert sc.n_agents == 100 and d == 0.5 and len(sc.safety.zones) == 2
    assert _smallest_distance(res) >= d * (1 - 1e-3)
    # zones, checked with other geometry code than the filter's (matplotlib's point-in-path)
    disk, poly = sc.safety.zones
    pos = res.positions.reshape(-1, 2)
    assert (np.hypot(*(pos - disk.center).T) >= disk.radius).all()
    assert not MplPath(poly.vertices).contains_points(pos).any()
    # every target has an agent on it and the mission cost is gone
    gap = res.positions[-1][:, None] - sc.target_positions()[None]  # (agent, target, 2)
    near = np.linalg.norm(gap, axis=-1).min(axis=0)
    assert (near < 0.25).all(), near
    assert res.cost[-1] <= 1e-3 * res.cost[0]
    # the probe saw the same smallest distance
    assert np.isclose(res.extra["safety_min_distance"].min(), _smallest_distance(res))


@pytest.mark.slow
def test_without_the_filter_the_same_crowd_collides(crowd):
    sc, _ = crowd
    res = dfs.simulate(dataclasses.replace(sc, safety=None), duration=15.0)
    assert _smallest_distance(res) < 0.5 * sc.safety.min_separation  # so the filter did work
    disk = sc.safety.zones[0]
    inside = np.hypot(*(res.positions.reshape(-1, 2) - disk.center).T) < disk.radius
    assert inside.any()


@pytest.mark.slow
def test_summary_reports_safety(crowd, tmp_path):
    _, res = crowd
    s = json.loads((res.save(tmp_path / "run", figure=False) / "summary.json").read_text())
    block = s["safety"]
    assert block["min_separation"] == 0.5 and block["obstacles"] == 2
    assert block["smallest_distance"] >= 0.5 * (1 - 1e-3)
    # the agents reported deadlocked: those the record shows held at least hold_time (5 s)
    longest = np.nan_to_num(res.extra["safety_held_s"]).max(axis=0)
    assert [d["agent"] for d in block["deadlocked"]] == np.flatnonzero(longest >= 5.0).tolist()
    assert [d["longest_hold_s"] for d in block["deadlocked"]] == longest[longest >= 5.0].tolist()
    ds = dfs.load_trajectory(tmp_path / "run" / "trajectory.nc")  # the record, written too
    np.testing.assert_array_equal(
        ds["safety_min_distance"].values, res.extra["safety_min_distance"]
    )
    np.testing.assert_array_equal(ds["safety_held_s"].values, res.extra["safety_held_s"])
    assert ds["safety_min_distance"].values.min() == pytest.approx(block["smallest_distance"])


def test_the_filter_leaves_safe_commands_alone():
    # far apart, no zone near: the command passes bit for bit (minimally invasive)
    sc = dfs.load_scenario("example")
    sc = dataclasses.replace(sc, safety=SafetyConfig(min_separation=0.5))
    sim = dfs.Simulator(sc)
    s = sim.reset()
    u = sim.evaluate(s).command
    np.testing.assert_array_equal(sim.safety(sim, s, u), np.clip(u, -np.inf, np.inf))
    assert sim.safety.qp_agents == 0


def _head_on(decay: float, steps: int = 60, vehicle=None):
    """Two agents driven straight at each other at full speed (outside commands)."""
    sc = dfs.load_scenario("example")
    g = dataclasses.replace(
        sc.agents[0], positions=[[-2.0, 0.0], [2.0, 1e-3]], headings=None,
        max_speed=None if vehicle else 2.0, vehicle=vehicle,
    )  # fmt: skip
    sc = dataclasses.replace(
        sc, agents=[g], safety=SafetyConfig(min_separation=1.0, decay=decay), events=()
    )
    sim = dfs.Simulator(sc)
    s = sim.reset()
    dist = []
    for _ in range(steps):
        s, _ = sim.step(s, {0: (2.0, 0.0), 1: (-2.0, 0.0)})
        dist.append(float(np.hypot(*(s.positions[0] - s.positions[1]))))
    return np.array(dist)


@pytest.mark.slow
@pytest.mark.parametrize("decay", [1.0, 0.5, 0.1])
def test_separation_is_exact_at_the_next_step(decay):
    # at dt = 0.05 and 2 units/s each, one step closes 0.2: a continuous-time CBF would
    # overshoot; the discrete one stops exactly at d (decay 1: in one step)
    dist = _head_on(decay, steps=150)
    assert dist.min() >= 1.0 * (1 - 1e-9)
    # and it gets there, not over-cautious (measured 1 + 4e-8, 1 + 9e-6, 1.026: with a slow
    # decay the two slide past each other before they close in)
    assert dist.min() <= {1.0: 1.0001, 0.5: 1.0001, 0.1: 1.05}[decay]
    # h' >= (1 - decay) h at every step, h = |r|² − d²
    h = np.concatenate([[16.0 + 1e-6 - 1.0], dist**2 - 1.0])
    assert (h[1:] >= (1 - decay) * h[:-1] - 1e-9).all()


@pytest.mark.slow
def test_double_integrator_that_can_brake_is_kept_exactly_apart():
    # max_accel · dt = 2 units/s: it can stop within a step, so every QP is feasible and the
    # filter's answer (a velocity reachable in one step) keeps the separation exactly
    di = dfs.DoubleIntegrator(max_accel=40.0, max_speed=2.0)
    dist = _head_on(0.5, steps=150, vehicle=di)
    assert 1.0 * (1 - 1e-9) <= dist.min() <= 1.0001


@pytest.mark.slow
def test_deadlock_behind_a_zone_is_reported(tmp_path):
    text = """
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.2
[footprints.sensor]
shape = "gaussian"
sigma = 1.0
radius = 2.0
[[agents]]
footprint = "sensor"
positions = [[-6.0, 0.0]]
max_speed = 1.0
[[targets]]
footprint = "sensor"
positions = [[6.0, 0.0]]
[[obstacles]]
shape = "disk"
center = [0.0, 0.0]
radius = 2.0
[simulation]
duration = 30.0
"""
    path = tmp_path / "wall.toml"
    path.write_text(text)
    res = dfs.simulate(dfs.load_scenario(path))
    assert np.hypot(*res.positions[-1, 0]) >= 2.0  # it never entered
    block = res.summary()["safety"]
    assert block["min_separation"] is None
    assert [d["agent"] for d in block["deadlocked"]] == [0], block
    assert block["deadlocked"][0]["longest_hold_s"] >= 5.0 and block["held_at_end"] == [0]


def test_polygon_zone_geometry_matches_matplotlib():
    v = np.array([[0.0, -1.0], [3.0, -1.0], [3.0, -4.0], [2.0, -4.0], [2.0, -2.0], [0.0, -2.0]])
    for verts in (v, v[::-1]):  # either orientation
        z = PolygonZone(verts)
        e1, e2 = z.triangles[:, 1] - z.triangles[:, 0], z.triangles[:, 2] - z.triangles[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
        assert np.isclose(area, 5.0)  # 3 x 1 + 1 x 2
        p = np.random.default_rng(0).uniform([-1, -5], [4, 0], (20000, 2))
        np.testing.assert_array_equal(z.contains(p), MplPath(verts).contains_points(p))
    d = DiskZone((1.0, 1.0), 2.0)
    np.testing.assert_array_equal(d.contains(np.array([[1, 2.9], [1, 3.1]])), [True, False])


@pytest.mark.slow
def test_the_filter_object_is_a_plain_hook():
    # usable from Python without a scenario key: Simulator(..., safety=SafetyFilter(cfg))
    sc = dfs.load_scenario("fig4a")
    f = SafetyFilter(SafetyConfig(min_separation=1.5, zones=[DiskZone((0.0, -2.0), 1.0)]))
    sim = dfs.Simulator(sc, safety=f, duration=5.0)
    res = dfs.simulate(sc, simulator=sim)
    assert _smallest_distance(res) >= 1.5 * (1 - 1e-9)


SAFE = """
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.5
[footprints.sensor]
shape = "gaussian"
sigma = 1.0
[[agents]]
footprint = "sensor"
positions = [[-5.0, 0.0], [-5.0, 1.0]]
[[targets]]
footprint = "sensor"
positions = [[5.0, 0.0]]
{extra}
"""


@pytest.mark.parametrize(
    ("extra", "key", "problem"),
    [
        ("[safety]\nmin_separation = 0.0", "safety.min_separation", "must be > 0 (got 0.0)"),
        ("[safety]\nmin_separation = 1.5", "agents[0].positions[1]",
         "closer than safety.min_separation = 1.5 to agents[0].positions[0] (distance 1)"),
        ("[safety]\ndecay = 1.5", "safety.decay", "must be <= 1"),
        ('[[obstacles]]\nshape = "polygon"\nvertices = [[0, 0], [2, 2], [2, 0], [0, 2]]',
         "obstacles[0].vertices", "the polygon intersects itself (edges 0 and 2 cross)"),
        ('[[obstacles]]\nshape = "disk"\ncenter = [-5.0, 0.4]\nradius = 0.5',
         "agents[0].positions[0]", "starts inside obstacles[0] (got [-5.0, 0.0])"),
        ('[[obstacles]]\nshape = "disk"\ncenter = [-5.0, 0.5]\nradius = 0.2\n'
         'vertices = [[0, 0], [1, 0], [0, 1]]',
         "obstacles[0].vertices", "unknown key for a 'disk' obstacle"),
        ('[[obstacles]]\nshape = "polygon"', "obstacles[0].vertices", "missing required key"),
        ('[[obstacles]]\nshape = "disk"\ncenter = [0.0, 0.0]\nradius = -1.0',
         "obstacles[0].radius", "must be > 0"),
    ],
)  # fmt: skip
def test_bad_safety_input_is_one_line_exit_2(tmp_path, extra, key, problem):
    path = tmp_path / "bad.toml"
    path.write_text(SAFE.format(extra=extra))
    with pytest.raises(dfs.ScenarioError) as info:
        dfs.load_scenario(path)
    assert str(info.value).startswith(f"{path}: {key}: "), str(info.value)
    assert problem in str(info.value), str(info.value)
    res = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert not (tmp_path / "out").exists()


def test_good_safety_file_loads(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(SAFE.format(extra="[safety]\nmin_separation = 0.9"))
    assert dfs.load_scenario(path).safety.min_separation == 0.9
