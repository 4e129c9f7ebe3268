"""The learning environments: the peers' own checkers (PettingZoo, Gymnasium), seeding, bad
actions, agents leaving and joining, rewards, and the paper's law as an expert policy that
reads the observations only."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import gymnasium
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import dfswarm as dfs
from dfswarm.envs import ActionError, ParallelSwarmEnv, SwarmEnv, expert_policy

# small and coarse, so that the checkers run a whole episode quickly
FAST = {"spacing": 0.4, "dt": 0.25, "duration": 5.0}
LOSS = {"spacing": 0.4, "dt": 0.25, "duration": 25.0}  # agent 2 is lost at t = 20 s


def churn_scenario() -> dfs.Scenario:
    """`loss` with a group of two added at t = 1 s and random losses (rate 0.3/s from 1 s)."""
    sc = dfs.load_scenario("loss")
    fp = sc.footprints["sensor"]
    add = dfs.AgentGroup(positions=[[0.0, 0.0], [1.0, -1.0]], footprints=fp, name="late")
    events = (*sc.events, dfs.Event(time=1.0, add=add))
    losses = dfs.RandomLosses(rate=0.3, seed=3, start=1.0)
    return dataclasses.replace(sc, events=events, random_losses=losses)


CASES = {
    "fig4a": ("fig4a", FAST),
    "teams": ("teams", FAST),
    "loss": ("loss", LOSS),
    "churn": (churn_scenario, {"spacing": 0.4, "dt": 0.25, "duration": 4.0}),
}


def make(cls, case, **kw):
    sc, opts = CASES[case]
    return cls(sc() if callable(sc) else sc, **opts, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("actions", ["continuous", "discrete"])
def test_pettingzoo_parallel_api(case, actions):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings too
        parallel_api_test(make(ParallelSwarmEnv, case, actions=actions), num_cycles=200)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["teams", "churn"])
def test_pettingzoo_seed(case):
    parallel_seed_test(lambda: make(ParallelSwarmEnv, case), num_cycles=50)


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("actions", ["continuous", "discrete"])
def test_gymnasium_check_env(case, actions):
    sc, opts = CASES[case]
    env = gymnasium.make("dfswarm/Mission-v0", scenario=sc() if callable(sc) else sc,
                         actions=actions, render_mode="rgb_array", **opts)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


def test_gymnasium_make_registered():
    env = gymnasium.make("dfswarm/Mission-v0", scenario="fig4a", **FAST)
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (5, 2)
    assert obs["active"].tolist() == [1.0] * 5
    assert info["cost"] == pytest.approx(env.unwrapped.mission.evaluation.cost)


# ---------------------------------------------------------------- seeding
def _rollout(env, seed, steps=12):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(7)
    out = [obs]
    for _ in range(steps):
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, *_ = env.step(act)
        out.append(obs)
        if not env.agents:
            break
    return out, env.mission.state


def test_same_seed_same_trajectory():
    env = make(ParallelSwarmEnv, "churn")
    a, sa = _rollout(env, 11)
    b, sb = _rollout(env, 11)
    assert len(a) == len(b)
    for oa, ob in zip(a, b, strict=True):
        assert oa.keys() == ob.keys()
        for agent in oa:
            for k in oa[agent]:
                np.testing.assert_array_equal(oa[agent][k], ob[agent][k])
    np.testing.assert_array_equal(sa.positions, sb.positions)
    np.testing.assert_array_equal(sa.status, sb.status)


@pytest.mark.slow
def test_seed_changes_the_random_losses():
    env = make(ParallelSwarmEnv, "churn")
    lost = set()
    for seed in range(6):
        _, st = _rollout(env, seed, steps=16)
        lost.add(tuple(np.flatnonzero(st.status == dfs.Status.LOST)))
    assert len(lost) > 1


# ---------------------------------------------------------------- bad actions
def test_bad_actions_name_the_agent_and_problem():
    env = make(ParallelSwarmEnv, "fig4a")
    env.reset(seed=0)
    ok = {a: np.zeros(2, np.float32) for a in env.agents}
    with pytest.raises(ActionError, match=r"agent_3: velocity is not finite"):
        env.step({**ok, "agent_3": np.array([np.nan, 0.0])})
    with pytest.raises(ActionError, match=r"agent_1: expected shape \(2,\), got \(3,\)"):
        env.step({**ok, "agent_1": np.zeros(3)})
    with pytest.raises(ActionError, match=r"no action for agent_4"):
        env.step({a: v for a, v in ok.items() if a != "agent_4"})
    with pytest.raises(ActionError, match=r"unknown agent 'bob'"):
        env.step({**ok, "bob": np.zeros(2)})
    assert env.mission.state.step == 0  # nothing was applied
    disc = make(ParallelSwarmEnv, "fig4a", actions="discrete")
    disc.reset()
    with pytest.raises(ActionError, match=r"agent_0: expected a move 0\.\.8 \(got 9\)"):
        disc.step({a: (9 if a == "agent_0" else 0) for a in disc.agents})
    gym_env = make(SwarmEnv, "fig4a")
    gym_env.reset()
    with pytest.raises(ActionError, match=r"expected shape \(5, 2\), got \(4, 2\)"):
        gym_env.step(np.zeros((4, 2)))
    bad = np.zeros((5, 2))
    bad[2, 1] = np.inf
    with pytest.raises(ActionError, match=r"agent_2: velocity is not finite"):
        gym_env.step(bad)


def test_inactive_rows_are_ignored_in_the_team_env():
    env = make(SwarmEnv, "churn")
    obs, _ = env.reset(seed=0)
    assert obs["active"].tolist() == [1] * 6 + [0, 0]  # the late group joins at t = 1 s
    assert not obs["error"][6:].any() and not obs["position"][6:].any()
    act = np.zeros((8, 2))
    act[6:] = np.nan  # masked rows: not even checked
    env.step(act)


# ---------------------------------------------------------------- agents leaving / joining
def test_lost_agent_terminates_and_leaves():
    env = make(ParallelSwarmEnv, "loss")
    env.reset()
    steps_to_loss = round(20.0 / 0.25)
    for k in range(steps_to_loss):
        obs, _rew, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
        if k < steps_to_loss - 1:
            assert "agent_2" in env.agents
    assert term["agent_2"] and not trunc["agent_2"] and "agent_2" in obs
    assert "agent_2" not in env.agents and len(env.agents) == 5
    assert not any(term[a] for a in env.agents)


def test_added_agents_join():
    env = make(ParallelSwarmEnv, "churn")
    env.reset(seed=0)
    assert "agent_6" not in env.agents and "agent_6" in env.possible_agents
    for _ in range(4):  # the group joins at t = 1 s, the 4th step at dt = 0.25 s
        obs, rew, *_ = env.step({a: np.zeros(2) for a in env.agents})
    assert {"agent_6", "agent_7"} <= set(obs) and "agent_6" in rew
    np.testing.assert_allclose(obs["agent_6"]["position"], [0.0, 0.0])


# ---------------------------------------------------------------- actions, rewards, obs
def test_discrete_move_goes_at_the_speed_limit():
    env = ParallelSwarmEnv("fig4a", actions="discrete", speed_limit=2.0, **FAST)
    env.reset()
    p0 = env.mission.state.positions.copy()
    env.step({a: (1 if a == "agent_2" else 0) for a in env.agents})  # move 1: +x
    d = env.mission.state.positions - p0
    np.testing.assert_allclose(d[2], [2.0 * 0.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(d[[0, 1, 3, 4]], 0.0, atol=1e-12)


def test_continuous_action_is_clipped_to_the_speed_limit():
    env = ParallelSwarmEnv("fig4a", speed_limit=1.0, **FAST)
    env.reset()
    p0 = env.mission.state.positions.copy()
    env.step({a: np.array([30.0, 40.0]) if a == "agent_2" else np.zeros(2) for a in env.agents})
    np.testing.assert_allclose(env.mission.state.positions[2] - p0[2], [0.15, 0.2], atol=1e-12)


def test_safety_filter_acts_after_the_actions():
    seen = []

    def halve(sim, state, u):  # a mission's safety hook: sees the commanded velocities
        seen.append(u.copy())
        return 0.5 * u

    env = ParallelSwarmEnv("fig4a", safety=halve, **FAST)
    env.reset()
    p0 = env.mission.state.positions.copy()
    env.step({a: np.array([1.0, 2.0]) for a in env.agents})
    np.testing.assert_allclose(seen[0], np.tile([1.0, 2.0], (5, 1)))
    moved = env.mission.state.positions - p0
    np.testing.assert_allclose(moved, np.tile([0.125, 0.25], (5, 1)), atol=1e-12)  # dt·u/2


def test_team_reward_is_the_fall_of_the_cost():
    env = make(ParallelSwarmEnv, "teams")
    env.reset()
    j0 = env.cost
    _, rew, *_ = env.step({a: np.array([1.0, -0.5]) for a in env.agents})
    assert len(set(rew.values())) == 1
    assert rew["agent_0"] == pytest.approx(j0 - env.cost, rel=1e-12, abs=1e-15)
    assert env.cost == pytest.approx(env.mission.sim.evaluate(env.mission.state).cost)


def test_share_reward_of_the_only_mover_is_the_team_reward():
    env = ParallelSwarmEnv("fig4a", reward="share", **FAST)
    env.reset()
    j0 = env.cost
    acts = {a: np.zeros(2) for a in env.agents}
    acts["agent_0"] = np.array([-1.0, 1.0])
    _, rew, *_ = env.step(acts)
    assert rew["agent_0"] == pytest.approx(j0 - env.cost, rel=1e-9)
    assert all(abs(rew[a]) < 1e-12 for a in env.agents if a != "agent_0")


def test_error_patch_is_the_block_mean_around_the_agent():
    env = ParallelSwarmEnv("fig4a", spacing=0.2, patch=5, coarsen=4)
    obs, _ = env.reset()
    m = env.mission
    e = np.maximum(m.evaluation.fields.error[0], 0.0)
    i0, j0 = (np.floor((m.state.positions[2] - (-10.0)) / 0.8)).astype(int)
    block = e[4 * i0 : 4 * i0 + 4, 4 * j0 : 4 * j0 + 4].mean()
    assert obs["agent_2"]["error"][2, 2] == pytest.approx(block, rel=1e-6)
    right = e[4 * (i0 + 1) : 4 * i0 + 8, 4 * j0 : 4 * j0 + 4].mean()
    assert obs["agent_2"]["error"][3, 2] == pytest.approx(right, rel=1e-6)


def test_neighbours_are_the_nearest_in_range():
    env = ParallelSwarmEnv("fig4a", neighbours=2, comm_range=5.0, **FAST)
    obs, _ = env.reset()
    pos = env.mission.state.positions
    o = obs["agent_0"]  # at (9, 4): only agent 3 at (7, 0) is within 5
    np.testing.assert_allclose(o["neighbours"][0], pos[3] - pos[0], rtol=1e-6)
    assert o["neighbour_mask"].tolist() == [1.0, 0.0]
    assert not o["neighbours"][1].any()


def test_render_draws_the_agents():
    env = ParallelSwarmEnv("fig4a", render_mode="rgb_array", **FAST)
    env.reset()
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert min(img.shape[:2]) >= 256
    # agent 2 at (-0.5, -4): its pixel is the agents' dark colour; y grows upwards
    h, w = img.shape[:2]
    px = int((-0.5 + 10) / 20 * w)
    py = int((10 - -4.0) / 20 * h)
    assert img[py, px].tolist() == [25, 25, 76]


# ---------------------------------------------------------------- the expert
def _run(env, policy):
    obs, _ = env.reset()
    costs = [env.cost]
    while env.agents:
        obs, *_ = env.step(policy(obs))
        costs.append(env.cost)
    return np.array(costs)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig4a", "teams", "loss"])
def test_expert_from_observations_matches_simulate(name):
    opts = {"spacing": 0.25, "duration": 40.0 if name == "fig4a" else 60.0}
    env = ParallelSwarmEnv(name, **opts)
    costs = _run(env, expert_policy(env))
    res = dfs.simulate(env.mission.scenario, duration=opts["duration"])
    assert len(costs) == len(res.cost)
    j0 = res.cost[0]
    # the whole cost curve and the final cost within 5 % (of J(0), J ends near 0)
    assert np.max(np.abs(costs - res.cost)) <= 0.05 * j0
    assert abs(costs[-1] - res.cost[-1]) <= 0.05 * max(res.cost[-1], 1e-6 * j0)
    # a random policy does far worse
    rng = np.random.default_rng(0)
    rand = _run(env, lambda obs: {a: rng.uniform(-1, 1, 2) * 20 for a in env.agents})
    assert rand[-1] > 0.3 * j0 > 100 * costs[-1]


@pytest.mark.slow
def test_expert_drives_the_team_env_too():
    env = SwarmEnv("fig4a", spacing=0.25, duration=40.0)
    pol = expert_policy(env)
    obs, info = env.reset()
    done = False
    while not done:
        obs, _r, term, trunc, info = env.step(pol(obs))
        done = term or trunc
    res = dfs.simulate(env.mission.scenario)
    assert abs(info["cost"] - res.cost[-1]) <= 0.05 * max(res.cost[-1], 1e-6 * res.cost[0])


@pytest.mark.slow
def test_termination_at_the_tolerance():
    env = ParallelSwarmEnv("fig4a", spacing=0.25, tolerance=0.5)
    pol = expert_policy(env)
    obs, _ = env.reset()
    while env.agents:
        obs, _rew, term, trunc, _ = env.step(pol(obs))
    assert all(term.values()) and not any(trunc.values())
    assert env.cost <= 0.5 and env.mission.state.time < env.mission.sim.duration


def test_missing_extra_is_named(monkeypatch):
    import importlib.util

    from dfswarm.envs.driver import require_rl

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda n, *a: None if n == "pettingzoo" else real(n, *a))  # fmt: skip
    with pytest.raises(ImportError, match=r"needs pettingzoo: pip install 'dfswarm\[rl\]'"):
        require_rl()
