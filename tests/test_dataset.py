"""The behaviour-cloning dataset: written, read back unchanged, its actions the expert's (the
paper's law computed from the observations alone) and what the environment applied."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from dfswarm.envs import SwarmEnv, expert_policy
from dfswarm.envs.dataset import collect, read_dataset, write_dataset
from dfswarm.envs.vector import VectorSwarmEnv

OPTS = {"spacing": 0.4, "dt": 0.1, "duration": 0.6}


@pytest.mark.parametrize("suffix", [".npz", ".parquet"])
def test_written_dataset_reads_back(tmp_path, suffix) -> None:
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    path = write_dataset(tmp_path / f"d{suffix}", "fig4a", num_envs=3, steps=8, seed=4, **OPTS)
    data = read_dataset(path)
    again = collect(VectorSwarmEnv("fig4a", 3, seed=4, **OPTS), 8, 4)
    assert set(data) == set(again)
    for k, v in again.items():
        assert data[k].dtype == v.dtype and data[k].shape == v.shape, k
        np.testing.assert_array_equal(data[k], v, err_msg=k)
    assert data["action"].shape == (24, 5, 2) and data["error"].shape == (24, 5, 9, 9)
    assert list(data["mission"][:6]) == [0, 1, 2, 0, 1, 2]
    ends = data["truncated"].reshape(8, 3)  # 6 steps an episode: the 6th step ends each
    assert ends[5].all() and not np.delete(ends, 5, axis=0).any()
    assert list(data["step"].reshape(8, 3)[:, 0]) == [0, 1, 2, 3, 4, 5, 0, 1]


def test_actions_are_the_experts_from_the_observations() -> None:
    env = VectorSwarmEnv("fig4a", 2, seed=1, **OPTS)
    data = collect(env, 5, 1)
    law = expert_policy(SwarmEnv("fig4a", **OPTS))  # reads descent, coverage, pull, near
    for r in range(len(data["action"])):
        obs = {k: data[k][r] for k in ("descent", "coverage", "pull", "demand_near")}
        np.testing.assert_allclose(data["action"][r], law(obs), rtol=1e-4, atol=1e-5)
    assert np.abs(data["action"]).max() > 0.1  # the law moves them


def test_bad_suffix_and_steps_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="suffix"):
        write_dataset(tmp_path / "d.csv", "fig4a", num_envs=1, steps=1, **OPTS)
    with pytest.raises(ValueError, match="steps must be >= 1"):
        collect(VectorSwarmEnv("fig4a", 1, **OPTS), 0)
