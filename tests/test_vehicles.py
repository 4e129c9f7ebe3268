"""Vehicle models (unicycle, double integrator): every recorded pose obeys the model's limits,
Fig. 4a still converges with unicycles, and bad [agents.vehicle] tables are refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner

import dfswarm as dfs
from dfswarm.apps.cli import main
from dfswarm.sim.dynamics import DoubleIntegrator, SingleIntegrator, Unicycle

MISSION = """\
name = "vehicles"

[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.2

[footprints.sensor]
shape = "gaussian"
sigma = 1.0
radius = 2.0

[[agents]]
footprint = "sensor"
positions = [[-6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]]
headings = [0.0, 1.0, -2.5]
{group}

[agents.vehicle]
{vehicle}

[[targets]]
footprint = "sensor"
positions = [[3.0, -3.0], [-2.0, 1.0], [0.0, 5.0]]

[controller]
law = "switching"

[simulation]
dt = 0.05
duration = 15.0
"""

UNICYCLE = 'model = "unicycle"\nmax_speed = 1.5\nmin_speed = 0.2\nmax_turn_rate = 0.8'
DOUBLE = 'model = "double_integrator"\nmax_accel = 0.5\nmax_speed = 1.2'


def _load(tmp_path, vehicle: str, group: str = "") -> dfs.Scenario:
    path = tmp_path / "m.toml"
    path.write_text(MISSION.format(vehicle=vehicle, group=group))
    return dfs.load_scenario(path)


def _interior(p: np.ndarray, margin: float = 1e-9) -> np.ndarray:
    """(T-1, n) True where a step starts and ends off the domain's edge (not cut short)."""
    ok = (np.abs(p) < 10.0 - margin).all(axis=-1)
    return ok[1:] & ok[:-1]


@pytest.mark.slow
def test_unicycle_poses_obey_every_limit(tmp_path):
    sc = _load(tmp_path, UNICYCLE)
    v = sc.agents[0].vehicle
    assert isinstance(v, Unicycle)
    assert (v.max_speed, v.min_speed, v.max_turn_rate) == (1.5, 0.2, 0.8)
    res = dfs.simulate(sc)
    dt = res.dt
    step = np.diff(res.positions, axis=0)  # (T-1, n, 2)
    dist = np.hypot(step[..., 0], step[..., 1])
    inner = _interior(res.positions)
    assert inner.mean() > 0.9
    assert dist.max() <= 1.5 * dt * (1 + 1e-12)
    assert dist[inner].min() >= 0.2 * dt * (1 - 1e-12)  # it never stops: min_speed > 0
    # it moves along its heading (explicit Euler: the heading at the step's start)
    th = res.headings[:-1]
    along = step[..., 0] * np.cos(th) + step[..., 1] * np.sin(th)
    np.testing.assert_allclose(along[inner], dist[inner], rtol=1e-9, atol=1e-12)
    turn = np.abs(np.diff(res.headings, axis=0))
    assert turn.max() <= 0.8 * dt * (1 + 1e-12)
    assert turn.max() >= 0.8 * dt * (1 - 1e-9)  # the limit is reached (it binds)
    # it cannot hold a point (min_speed > 0) but still does the job roughly: measured 0.21
    assert res.cost[-1] < 0.5 * res.cost[0]


def test_unicycle_heading_is_the_vehicles_not_the_laws():
    # an oriented footprint turns with the vehicle: θ' = θ + dt ω with ω from heading tracking,
    # whatever heading rate the law asked for
    v = Unicycle(max_speed=1.0, max_turn_rate=0.5, heading_gain=2.0)
    grid = dfs.load_scenario("example").grid
    p, th = np.zeros((2, 2)), np.array([0.0, 0.0])
    cmd = np.array([[0.0, 1.0], [1.0, 0.0]])  # 90° to the left; straight ahead
    new, th2, vel = v.move(grid, p, th, np.zeros((2, 2)), cmd, np.array([9.0, 9.0]), 0.1)
    np.testing.assert_allclose(th2, [0.05, 0.0])  # clipped at 0.5 rad/s; none needed
    np.testing.assert_allclose(vel, [[0.0, 0.0], [1.0, 0.0]], atol=1e-15)  # faces away: v = 0
    np.testing.assert_allclose(new, [[0.0, 0.0], [0.1, 0.0]])


@pytest.mark.slow
def test_double_integrator_obeys_acceleration_and_speed_limits(tmp_path):
    sc = _load(tmp_path, DOUBLE)
    assert isinstance(sc.agents[0].vehicle, DoubleIntegrator)
    res = dfs.simulate(sc)
    dt = res.dt
    vel = np.diff(res.positions, axis=0) / dt  # semi-implicit Euler: p' = p + dt v'
    speed = np.hypot(vel[..., 0], vel[..., 1])
    assert speed.max() <= 1.2 * (1 + 1e-9)
    inner = _interior(res.positions)
    both = inner[1:] & inner[:-1]
    acc = np.hypot(*np.moveaxis(np.diff(vel, axis=0), -1, 0)) / dt
    acc0 = speed[0] / dt  # from rest
    assert acc[both].max() <= 0.5 * (1 + 1e-6) and acc0.max() <= 0.5 * (1 + 1e-6)
    assert acc[both].max() >= 0.5 * (1 - 1e-6)  # the limit binds
    assert res.cost[-1] < 0.5 * res.cost[0]


def test_double_integrator_state_is_the_velocity():
    sim = dfs.Simulator(dfs.load_scenario("example"))
    sim.vehicles = [DoubleIntegrator(max_accel=1.0)] * len(sim.vehicles)
    s0 = sim.reset()
    cmd = np.full((s0.n_agents, 2), np.nan)
    cmd[0] = (3.0, 4.0)  # 5 units/s: needs 5 s at 1 unit/s²
    s1, _ = sim.step(s0, cmd)
    np.testing.assert_allclose(s1.velocities[0], [0.6 * sim.dt, 0.8 * sim.dt])
    np.testing.assert_allclose(s1.positions[0] - s0.positions[0], sim.dt * s1.velocities[0])


def _time_to_one_percent(res) -> float:
    ok = np.flatnonzero(res.cost <= 0.01 * res.cost[0])
    assert ok.size, f"never reached 1 % (final cost {res.cost[-1]:.3g} of {res.cost[0]:.3g})"
    return float(res.time[ok[0]])


@pytest.mark.slow
def test_fig4a_with_unicycles_covers_all_targets_within_twice_the_time():
    sc = dfs.load_scenario("fig4a")
    uni = Unicycle(max_speed=1.0, max_turn_rate=1.0)
    sc_u = dataclasses.replace(sc, agents=[dataclasses.replace(g, vehicle=uni) for g in sc.agents])
    t_si = _time_to_one_percent(dfs.simulate(sc, duration=60.0))
    res = dfs.simulate(sc_u, duration=60.0)
    t_uni = _time_to_one_percent(res)
    assert t_uni <= 2 * t_si, (t_uni, t_si)  # measured on this machine: 40.2 s vs 27.7 s
    # every target has an agent on it
    gap = res.positions[-1][:, None] - sc.target_positions()[None]  # (agent, target, 2)
    near = np.linalg.norm(gap, axis=-1).min(axis=0)
    assert (near < 0.1).all(), near


def test_no_vehicle_table_is_the_single_integrator_bit_for_bit(tmp_path):
    plain = _load(tmp_path, 'model = "single_integrator"', "max_speed = 1.0")
    assert isinstance(plain.agents[0].vehicle, SingleIntegrator)
    path = tmp_path / "plain.toml"
    path.write_text(
        MISSION.format(vehicle="", group="max_speed = 1.0").replace("[agents.vehicle]", "")
    )
    a = dfs.simulate(dfs.load_scenario(path), duration=2.0)
    b = dfs.simulate(plain, duration=2.0)
    np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.parametrize(
    ("vehicle", "group", "key", "problem"),
    [
        ('model = "unicycle"\nmax_speed = 0.0\nmax_turn_rate = 1.0', "",
         "agents[0].vehicle.max_speed", "must be > 0 (got 0.0)"),
        ('model = "double_integrator"\nmax_accel = 1.0\nmax_speed = -2.0', "",
         "agents[0].vehicle.max_speed", "must be > 0 (got -2.0)"),
        ('model = "unicycle"\nmax_speed = 1.0', "", "agents[0].vehicle.max_turn_rate",
         "missing required key (for a 'unicycle' vehicle)"),
        ('model = "double_integrator"\nmax_speed = 1.0', "", "agents[0].vehicle.max_accel",
         "missing required key"),
        ('model = "single_integrator"\nmax_accel = 1.0', "", "agents[0].vehicle.max_accel",
         "unknown key for a 'single_integrator' vehicle"),
        ('model = "unicycle"\nmax_speed = 1.0\nmin_speed = 2.0\nmax_turn_rate = 1.0', "",
         "agents[0].vehicle", "min_speed must lie in [0, max_speed = 1]"),
        ('model = "rocket"', "", "agents[0].vehicle.model", "must be 'single_integrator'"),
        ('model = "unicycle"\nmax_speed = 1.0\nmax_turn_rate = 1.0', "max_speed = 2.0",
         "agents[0].vehicle.max_speed", "give max_speed here or in the group, not both"),
    ],
)  # fmt: skip
def test_bad_vehicle_is_one_line_exit_2(tmp_path, vehicle, group, key, problem):
    path = tmp_path / "bad.toml"
    path.write_text(MISSION.format(vehicle=vehicle, group=group))
    with pytest.raises(dfs.ScenarioError) as info:
        dfs.load_scenario(path)
    assert str(info.value).startswith(f"{path}: {key}: ") and problem in str(info.value)
    res = CliRunner().invoke(main, ["validate", str(path)])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert "Traceback" not in res.output


def test_unicycle_group_speed_is_its_max_speed(tmp_path):
    sc = _load(tmp_path, 'model = "unicycle"\nmax_turn_rate = 1.0', "max_speed = 0.7")
    assert sc.agents[0].vehicle.max_speed == 0.7
