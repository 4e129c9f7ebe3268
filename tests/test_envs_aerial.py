"""The learning environments on a mission with altitudes: the peers' checkers, the climb
component of an action (the simulator's own vertical step), the expert's 3-D command from
the observations against simulate(), and bad actions refused."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import gymnasium
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import dfswarm as dfs
from dfswarm.envs import ActionError, ParallelSwarmEnv, SwarmEnv, expert_policy
from dfswarm.sim.simulator import CommandError

FAST = {"spacing": 0.4, "dt": 0.25, "duration": 5.0}


def test_spaces_carry_the_altitude_and_the_climb():
    env = ParallelSwarmEnv("aerial", **FAST)
    obs, _ = env.reset()
    o = obs["agent_0"]
    # the aerial mission: z0 = 2.5 in [0.5, 8], |ż| <= 0.5, max_speed 1
    assert o["altitude"].tolist() == [2.5] and o["altitude_range"].tolist() == [0.5, 8.0]
    space = env.action_space("agent_0")
    assert space.shape == (3,)
    assert space.high.tolist() == [1.0, 1.0, 0.5] and space.low.tolist() == [-1.0, -1.0, -0.5]
    assert SwarmEnv("aerial", **FAST).action_space.shape == (4, 3)
    # −∂J/∂z observed is the simulator's own altitude descent
    ev = env.mission.current()[1]
    assert np.allclose(o["descent_z"][0], ev.descent_z[0], rtol=1e-6)
    # the team expert commands what the per-agent one does, climb included
    team = SwarmEnv("aerial", **FAST)
    tobs, _ = team.reset()
    per = expert_policy(env)(obs)
    u = expert_policy(team)(tobs)
    assert u.shape == (4, 3) and np.array_equal(u, np.stack([per[a] for a in env.agents]))
    assert (u[:, 2] != 0).any()
    # a planar mission has none of it
    flat = ParallelSwarmEnv("fig4a", **FAST)
    fo, _ = flat.reset()
    assert "altitude" not in fo["agent_0"] and flat.action_space("agent_0").shape == (2,)


def test_pettingzoo_parallel_api_aerial():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(ParallelSwarmEnv("aerial", **FAST), num_cycles=30)


def test_gymnasium_check_env_aerial():
    env = gymnasium.make("dfswarm/Mission-v0", scenario="aerial", render_mode="rgb_array", **FAST)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_climb_moves_z_as_the_simulator_does():
    env = ParallelSwarmEnv("aerial", **FAST)
    env.reset()
    z0 = env.mission.state.altitudes.copy()
    dt = env.mission.sim.dt
    actions = {
        "agent_0": np.array([0.2, 0.0, 0.3], np.float32),  # within the limit
        "agent_1": np.array([0.0, 0.2, 5.0], np.float32),  # clipped to +0.5
        "agent_2": np.array([0.0, 0.0, -9.0], np.float32),  # clipped to -0.5
        "agent_3": np.array([0.0, 0.0, 0.0], np.float32),  # holds its altitude
    }
    env.step(actions)
    z1 = env.mission.state.altitudes
    vz = np.array([np.float32(0.3), 0.5, -0.5, 0.0])
    assert np.allclose(z1, z0 + dt * vz, rtol=0, atol=1e-12)
    # the same outside command through a Simulator of the same mission
    sim = dfs.Simulator(env.mission.scenario, dt=dt, duration=FAST["duration"])
    cmd = np.array([a for a in actions.values()], dtype=float)
    cmd[:, 2] = np.clip(cmd[:, 2], -0.5, 0.5)
    new, _info = sim.step(sim.reset(), command=cmd)
    assert np.array_equal(new.altitudes, z1)
    assert np.array_equal(new.positions, env.mission.state.positions)
    # a two-component command to the simulator holds the altitude
    held, _ = sim.step(sim.reset(), command=cmd[:, :2])
    assert np.array_equal(held.altitudes, z0)


def test_altitude_kept_within_its_bounds():
    env = SwarmEnv("aerial", spacing=0.4, dt=1.0, duration=10.0)
    env.reset()
    a = np.zeros((4, 3), np.float32)
    a[:, 2] = -0.5
    for _ in range(5):  # 2.5 − 5 × 0.5 = 0 < min_altitude = 0.5
        obs, *_ = env.step(a)
    assert np.allclose(obs["altitude"][:, 0], 0.5)


def test_bad_actions_refused():
    env = ParallelSwarmEnv("aerial", **FAST)
    env.reset()
    good = {a: np.zeros(3, np.float32) for a in env.agents}
    with pytest.raises(ActionError, match=r"agent_1: expected shape \(3,\)"):
        env.step({**good, "agent_1": np.zeros(2)})
    with pytest.raises(ActionError, match="agent_2: velocity is not finite"):
        env.step({**good, "agent_2": np.array([0.0, 0.0, np.nan])})
    team = SwarmEnv("aerial", **FAST)
    team.reset()
    with pytest.raises(ActionError, match=r"expected shape \(4, 3\), got \(4, 2\)"):
        team.step(np.zeros((4, 2)))
    # a planar mission refuses a climb component, env and simulator alike
    flat = ParallelSwarmEnv("fig4a", **FAST)
    flat.reset()
    with pytest.raises(ActionError, match=r"expected shape \(2,\)"):
        flat.step({a: np.zeros(3) for a in flat.agents})
    sim = dfs.Simulator(dfs.load_scenario("fig4a"))
    n = sim.reset().n_agents
    with pytest.raises(CommandError, match=rf"expected shape \({n}, 2\), got \({n}, 3\)"):
        sim.step(sim.reset(), command=np.zeros((n, 3)))


@pytest.mark.slow
def test_expert_from_observations_matches_simulate_aerial():
    opts = {"spacing": 0.25, "duration": 40.0}
    env = ParallelSwarmEnv("aerial", **opts)
    pol = expert_policy(env)
    obs, _ = env.reset()
    costs, alts = [env.cost], [env.mission.state.altitudes.copy()]
    while env.agents:
        obs, *_ = env.step(pol(obs))
        costs.append(env.cost)
        alts.append(env.mission.state.altitudes.copy())
    res = dfs.simulate(env.mission.scenario, duration=opts["duration"])
    assert len(costs) == len(res.cost)
    j0 = res.cost[0]
    # the observations are float32: the runs agree to ~1e-9 (measured), asked to 1e-6
    assert np.max(np.abs(np.array(costs) - res.cost)) <= 1e-6 * j0
    # the altitudes too: the cameras climb and descend as the law flies them
    assert np.max(np.abs(np.array(alts) - res.altitudes)) <= 1e-6
    assert np.ptp(res.altitudes[-1]) > 1.0  # they did choose different altitudes
