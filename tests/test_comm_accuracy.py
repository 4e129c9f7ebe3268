"""``[communication] accuracy`` (issue 20): each agent's corrections on a coarser grid, their
error against the exact method measured, the exact method untouched by default."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.apps.bench_cases import make_case
from dfswarm.core.coarse import block_mean, coarse_frame, coarsening
from dfswarm.core.estimate import footprint_tables
from dfswarm.sim.information import knowledge_model

N = 250  # the paper's density (2.5 agents per unit²) on [−5, 5]², the paper's DF and spacing


def _mission(know: str, rng: float, accuracy: float = 0.0) -> dfs.Scenario:
    base = make_case("accuracy", "switching", N, 200, 10.0, 40.0, 5, origin=-5.0).scenario()
    comm = dfs.Communication(knowledge=know, range=rng, accuracy=accuracy)
    return dataclasses.replace(base, communication=comm, duration=20 * base.dt)


@pytest.fixture(scope="module", params=[("neighbors", 1.0), ("neighbors", 4.0), ("gossip", 2.0)],
                ids=lambda p: f"{p[0]}-{p[1]:g}")  # fmt: skip
def moment(request):
    """An instant of a decentralised run (a few steps in: tables filled, agents spread)."""
    sim = dfs.Simulator(_mission(*request.param))
    state = sim.reset()
    for _ in range(3):
        state, _ = sim.step(state)
    return request.param, sim, state, sim.evaluate(state).informed


def _answers(view) -> dict[str, np.ndarray]:
    agents = np.arange(N)
    loc = view.local(agents, 2.0)
    return {"descent": loc.descent, "contribution": loc.contribution,
            "capacity": loc.capacity, "potential": view.potential(agents, 1.0, 1e-6),
            "estimate_error": view.estimate_error()}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("accuracy", [0.02, 0.1])
def test_each_agents_answers_err_by_at_most_the_accuracy(moment, accuracy):
    """Per agent, the potential field (the answer with coarse corrections, at the law's
    default γ_D, where its kernel is steepest) differs from the exact method's by at most
    ``accuracy`` times the largest exact one in the swarm, the estimate's L1 error by at
    most ``accuracy``; the local integrals (−∂J/∂p, C^R, ∫D_i) are the exact method's."""
    (know, rng), _sim, state, exact_view = moment
    view = knowledge_model(dataclasses.replace(exact_view_comm(know, rng), accuracy=accuracy)
                           ).fields(exact_view.fs, state)  # fmt: skip
    assert view.coarsening == (4 if accuracy == 0.02 else 10)  # s ≤ 0.224, 0.5
    got, want = _answers(view), _answers(exact_view)
    err = np.linalg.norm(got["potential"] - want["potential"], axis=1)
    scale = np.linalg.norm(want["potential"], axis=1).max()
    assert 0.0 < err.max() <= accuracy * scale, err.max() / scale  # (> 0: the coarse grid)
    for name in ("descent", "contribution", "capacity"):
        np.testing.assert_array_equal(got[name], want[name])
    assert np.nanmax(np.abs(got["estimate_error"] - want["estimate_error"])) <= accuracy


def exact_view_comm(know: str, rng: float) -> dfs.Communication:
    return dfs.Communication(knowledge=know, range=rng)


def test_a_tiny_accuracy_is_the_exact_method_to_the_bit():
    """An accuracy too small to coarsen (c = 1) takes the exact path: the same trajectory to
    the bit as accuracy = 0 (the default)."""
    runs = []
    for accuracy in (0.0, 1e-4):  # s ≤ 0.016: c = 1
        sim = dfs.Simulator(_mission("neighbors", 1.0, accuracy))
        state = sim.reset()
        for _ in range(2):
            state, _ = sim.step(state)
        runs.append(state.positions)
    np.testing.assert_array_equal(*runs)


def test_coarsening_follows_the_footprints_length_scales():
    """s ≤ σ·√(accuracy/0.4) for a Gaussian, s ≤ r·accuracy/2 for a disk, the smallest rules."""
    gauss = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    disk = dfs.DiskFootprint(1.0, 2.0)
    kinds, prms = footprint_tables([gauss], 0.05)[:2]
    assert coarsening(0.0, kinds, prms, 0.05) == 1
    assert coarsening(1e-3, kinds, prms, 0.05) == 1  # s ≤ 0.05: one cell
    assert coarsening(1e-2, kinds, prms, 0.05) == 3  # s ≤ 0.158
    assert coarsening(0.05, kinds, prms, 0.05) == 7  # s ≤ 0.354
    kinds, prms = footprint_tables([gauss, disk], 0.05)[:2]
    assert coarsening(0.5, kinds, prms, 0.05) == 10  # the disk: s ≤ 2·0.5/2 = 0.5


def test_block_means_and_the_coarse_frame():
    f = np.arange(35.0).reshape(5, 7)
    m = block_mean(f, 2)
    assert m.shape == (3, 4)
    assert m[0, 0] == (0 + 1 + 7 + 8) / 4
    assert m[2, 3] == f[4, 6] / 4  # a corner block: one cell and three of padding
    np.testing.assert_allclose(m.sum() * 4, f.sum())  # the integral is kept
    x0, y0, dx, dy = coarse_frame(-1.0, 2.0, 0.1, 0.2, 3)
    assert (x0, y0, dx, dy) == pytest.approx((-0.9, 2.2, 0.3, 0.6))  # the blocks' centres


def test_accuracy_is_read_from_the_mission_and_written_back(tmp_path):
    from dfswarm.mission.dump import scenario_files

    f = tmp_path / "m.toml"
    f.write_text(MISSION)
    sc = dfs.load_scenario(f)
    assert sc.communication is not None and sc.communication.accuracy == 0.05
    assert "accuracy = 0.05" in scenario_files(sc)["mission.toml"].decode()


MISSION = """\
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.1

[footprints.sensor]
shape = "gaussian"
sigma = 0.5
radius = 1.0

[[targets]]
footprint = "sensor"
positions = [[1.0, 1.0]]

[[agents]]
footprint = "sensor"
positions = [[0.0, -1.0], [0.5, -1.5]]

[communication]
knowledge = "neighbors"
range = 1.0
accuracy = 0.05
"""
