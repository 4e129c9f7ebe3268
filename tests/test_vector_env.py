"""The batched environments: every copy of VectorSwarmEnv is SwarmEnv on its mission (the same
observations, rewards and ends), one copy passes Gymnasium's checker, autoreset gives the next
mission's first observation, bad actions name the mission and agent; the VMAS layout."""

from __future__ import annotations

import sys

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env

from dfswarm.envs import ActionError, MultiAgentVectorEnv, SwarmEnv, VectorSwarmEnv

OPTS = {"spacing": 0.4, "dt": 0.1, "duration": 1.2}


def copies(env: VectorSwarmEnv) -> list[SwarmEnv]:
    """SwarmEnv on each copy's current mission."""
    out = []
    for m in env.missions.batch.missions:
        assert m is not None
        out.append(SwarmEnv(m.scenario, coarsen=env.missions.driver.observer.coarsen))
    return out


def assert_obs_equal(batch: dict, b: int, single: dict) -> None:
    assert set(batch) == set(single)
    for k, v in single.items():
        np.testing.assert_allclose(batch[k][b], v, rtol=1e-5, atol=1e-6, err_msg=k)


def test_every_copy_is_swarmenv_on_its_mission() -> None:
    env = VectorSwarmEnv("fig4a", 3, seed=5, generator={"demand": 2}, **OPTS)
    obs, _ = env.reset()
    singles = copies(env)
    sobs = [s.reset()[0] for s in singles]
    for b in range(3):
        assert_obs_equal(obs, b, sobs[b])
    rng = np.random.default_rng(1)
    for _ in range(8):
        act = rng.uniform(-25, 25, (3, 5, 2)).clip(-20, 20).astype(np.float32)
        obs = step_alike(env, singles, act)


def step_alike(env, singles, act):
    """One step of the batch and of each copy alone: the same observations, rewards and ends."""
    obs, rew, term, trunc, _ = env.step(act)
    for b, s in enumerate(singles):
        o, r, te, tr, _ = s.step(act[b])
        assert_obs_equal(obs, b, o)
        assert abs(rew[b] - r) <= 1e-5 * max(1.0, abs(r))
        assert (term[b], trunc[b]) == (te, tr)
    return obs


def test_one_copy_passes_gymnasiums_checker_and_spaces_agree() -> None:
    env = VectorSwarmEnv("fig4a", 2, **OPTS)
    obs, _ = env.reset(seed=2)
    one = copies(env)[0]
    check_env(one, skip_render_check=True)
    assert env.single_observation_space == one.observation_space
    assert env.single_action_space == one.action_space
    assert env.observation_space.contains(obs) and env.num_envs == 2
    assert env.action_space.shape == (2, 5, 2)


def test_autoreset_gives_the_next_missions_first_observation() -> None:
    env = VectorSwarmEnv("fig4a", 2, seed=3, **OPTS)  # 12 steps an episode
    env.reset()
    zero = np.zeros((2, 5, 2), np.float32)
    for _ in range(11):
        _, _, _, trunc, info = env.step(zero)
        assert not trunc.any() and "final_obs" not in info
    before = env.missions.batch.positions.copy()
    obs, _, _, trunc, info = env.step(zero)
    assert trunc.all() and info["_final_obs"].all()
    np.testing.assert_allclose(info["final_obs"][0]["position"], before[0], atol=1e-6)
    fresh = copies(env)
    for b in range(2):
        assert_obs_equal(obs, b, fresh[b].reset()[0])
        assert not np.allclose(obs["position"][b], before[b])


def test_reset_with_a_seed_is_reproducible() -> None:
    env = VectorSwarmEnv("fig4a", 2, **OPTS)
    a, _ = env.reset(seed=7)
    env.step(np.zeros((2, 5, 2), np.float32))
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    d, _ = env.reset()  # the generator's next missions, not the same again
    assert np.array_equal(a["position"], b["position"])
    assert not np.array_equal(a["position"], c["position"])
    assert not np.array_equal(c["position"], d["position"])


def test_bad_actions_are_refused_naming_mission_and_agent() -> None:
    env = VectorSwarmEnv("fig4a", 3, **OPTS)
    env.reset()
    a = np.zeros((3, 5, 2), np.float32)
    a[1, 4, 0] = np.nan
    with pytest.raises(ActionError, match=r"mission 1, agent 4: velocity is not finite"):
        env.step(a)
    a[1, 4, 0] = 30.0  # the space is [-20, 20]²
    with pytest.raises(ActionError, match=r"mission 1, agent 4: .* outside the action space"):
        env.step(a)
    with pytest.raises(ActionError, match=r"expected shape \(3, 5, 2\)"):
        env.step(np.zeros((5, 2)))


def test_as_torch_names_what_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # as if torch were not installed
    with pytest.raises(ImportError, match="pip install torch"):
        VectorSwarmEnv("fig4a", 2, as_torch=True, **OPTS)


def test_vmas_layout_is_the_vector_envs_observation_per_agent() -> None:
    vec = VectorSwarmEnv("fig4a", 4, seed=1, **OPTS)
    obs, _ = vec.reset()
    ma = MultiAgentVectorEnv("fig4a", 4, seed=1, **OPTS)
    lst = ma.reset(seed=1)
    assert len(lst) == ma.n_agents == 5 and lst[0].shape == (4, ma.obs_dim)
    for i in range(5):
        flat = np.concatenate([obs[k][:, i].reshape(4, -1) for k, _ in ma.layout], axis=1)
        np.testing.assert_array_equal(lst[i], flat)
    act = [np.full((4, 2), 0.5, np.float32)] * 5
    _, rews, dones, infos = ma.step(act)
    _, vr, *_ = vec.step(np.stack(act, axis=1))
    np.testing.assert_array_equal(rews[0], vr)
    assert len(rews) == len(infos) == 5 and dones.shape == (4,)
    assert ma.observation_space[0].shape == (ma.obs_dim,)
    assert all(ma.action_space[i].contains(act[i][0]) for i in range(5))
    with pytest.raises(ActionError, match="one per agent"):
        ma.step(act[:2])
    first = ma.missions.batch.positions.copy()
    ma.reset_at(2)
    assert not np.array_equal(ma.missions.batch.positions[2], first[2])
    np.testing.assert_array_equal(ma.missions.batch.positions[1], first[1])


def test_as_torch_shares_memory_with_the_batch() -> None:
    torch = pytest.importorskip("torch")
    env = VectorSwarmEnv("fig4a", 2, as_torch=True, **OPTS)
    obs, _ = env.reset(seed=1)
    assert isinstance(obs["error"], torch.Tensor) and obs["error"].dtype == torch.float32
    ref = VectorSwarmEnv("fig4a", 2, **OPTS)
    want, _ = ref.reset(seed=1)
    for k, v in want.items():
        np.testing.assert_array_equal(obs[k].numpy(), v, err_msg=k)
    a = torch.zeros((2, 5, 2))
    obs, rew, term, _, _ = env.step(a)
    assert isinstance(rew, torch.Tensor) and rew.shape == (2,) and term.dtype == torch.bool
    t = env._out(env.missions.batch.cost)  # torch.from_numpy: the same memory, no copy
    assert t.data_ptr() == env.missions.batch.cost.ctypes.data


@pytest.mark.parametrize("vehicle", ["unicycle", "double integrator"])
def test_copies_with_other_vehicles_are_swarmenv(vehicle: str) -> None:
    """The unicycle and the double integrator in the batch: each copy's observations (its
    headings and velocities among them), rewards and ends are SwarmEnv's on its mission."""
    import dataclasses

    import dfswarm as dfs
    from dfswarm.envs.vector import template
    from dfswarm.sim.batch import MissionGenerator

    models = {"unicycle": dfs.Unicycle(max_speed=3.0, max_turn_rate=2.0, min_speed=0.1),
              "double integrator": dfs.DoubleIntegrator(max_accel=3.0, max_speed=3.0)}  # fmt: skip
    veh = models[vehicle]
    sc = template("fig4a", **OPTS)
    sc = dataclasses.replace(sc, agents=[dataclasses.replace(sc.agents[0], vehicle=veh,
                                                             max_speed=None)])  # fmt: skip
    env = VectorSwarmEnv(MissionGenerator(sc, seed=4, demand=1), 2)
    obs, _ = env.reset()
    singles = copies(env)
    for b, s in enumerate(singles):
        assert_obs_equal(obs, b, s.reset()[0])
    rng = np.random.default_rng(2)
    for _ in range(6):
        obs = step_alike(env, singles, rng.uniform(-3, 3, (2, 5, 2)).astype(np.float32))
    assert np.abs(obs["velocity"]).max() > 0 and np.ptp(obs["heading"][..., 1]) > 0
