"""The whole framework (issue 4): teams and tasks, moving targets, losses, rasters."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.simulate import ACTIVE, LOST, PENDING

BOX = ((-10.0, 10.0), (-10.0, 10.0))
FP = dfs.GaussianFootprint(1.0, 1.0, 2.0)


def grid(spacing=0.1):
    return dfs.Grid(BOX, spacing)


# ------------------------------------------------------------ several tasks, two teams
@pytest.mark.slow
def test_two_teams_end_on_their_own_tasks_targets_and_each_task_cost_falls():
    sc = dfs.load_scenario("teams")
    survey, track = sc.tasks
    res = dfs.simulate(sc)
    end = res.final_positions()
    for team, task in ((slice(0, 2), survey), (slice(2, 5), track)):
        targets = np.array([t.position for t in task.targets])
        d = np.linalg.norm(end[team, None, :] - targets[None], axis=-1)
        assert d.min(axis=1).max() < 0.05  # every agent on one of its own task's targets
        assert len(set(d.argmin(axis=1))) == len(targets)  # distinct targets
    assert (res.task_cost[-1] < 1e-3 * res.task_cost[0]).all()
    assert res.membership[0, :2, 0].all() and not res.membership[0, :2, 1].any()
    np.testing.assert_allclose(res.cost, res.task_cost.sum(axis=1), rtol=1e-12)


def test_mission_cost_is_the_weighted_sum_and_the_gradient_descends_it():
    a = dfs.Task("a", [dfs.Target(FP, (1.0, 1.0))], weight=2.0)
    b = dfs.Task("b", [dfs.Target(FP, (-1.0, 0.5))], weight=0.5)
    sc = dfs.Scenario(
        grid(0.1), [dfs.AgentGroup([[0.2, 0.1], [-0.3, 0.6]], {"a": FP, "b": FP})], [a, b],
        law=dfs.GradientLaw(1.0),
    )  # fmt: skip
    pos = sc.initial_positions
    fs = sc.fields(pos)
    assert fs.cost == pytest.approx(2.0 * fs.task_cost[0] + 0.5 * fs.task_cost[1], rel=1e-12)
    h = 1e-5
    fd = np.zeros_like(pos)
    for i in range(2):
        for c in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[i, c] += h
            p2[i, c] -= h
            fd[i, c] = (sc.cost(p1) - sc.cost(p2)) / (2 * h)
    np.testing.assert_allclose(sc.control(pos), -fd, rtol=1e-3)


def test_primary_task_agent_moves_for_it_alone_but_counts_in_both():
    a = dfs.Task("a", [dfs.Target(FP, (2.0, 0.0))])
    b = dfs.Task("b", [dfs.Target(FP, (-2.0, 0.0))])
    sc = dfs.Scenario(
        grid(0.1), [dfs.AgentGroup([[0.0, 0.0]], {"a": FP, "b": FP}, primary="a")], [a, b],
        law=dfs.GradientLaw(1.0),
    )  # fmt: skip
    u = sc.control(sc.initial_positions)
    assert u[0, 0] > 0.01 and abs(u[0, 1]) < 1e-9  # towards a's target only
    fs = sc.fields(sc.initial_positions)
    assert fs.current[1].max() == pytest.approx(1.0, abs=0.01)  # its DF counts in task b


# ------------------------------------------------------------ moving and appearing targets
@pytest.mark.slow
def test_a_moving_target_stays_covered_after_capture():
    sc = dfs.load_scenario("moving")
    res = dfs.simulate(sc)
    bound = 0.02 * res.cost[0]
    captured = np.flatnonzero(res.cost < bound)
    assert captured.size and res.time[captured[0]] < 10.0
    assert res.cost[captured[0] :].max() < bound
    np.testing.assert_allclose(res.target_positions[-1, 0], [-6, -6], atol=1e-9)


@pytest.mark.slow
def test_constant_velocity_target_and_a_target_that_appears():
    late = dfs.Target(FP, (5.0, 5.0), schedule=dfs.Schedule(appear=10.0))
    drift = dfs.Target(FP, (-5.0, 0.0), velocity=(0.1, 0.0))
    sc = dfs.Scenario(
        grid(0.2), [dfs.AgentGroup([[-5.0, 0.0], [0.0, 8.0]], FP)],
        [dfs.Task("t", [late, drift])], duration=20.0,
    )  # fmt: skip
    res = dfs.simulate(sc)
    assert np.isnan(res.target_positions[0, 0, 0]) and not np.isnan(res.target_positions[-1, 0, 0])
    np.testing.assert_allclose(res.target_positions[-1, 1], [-3.0, 0.0], atol=1e-9)
    i = np.searchsorted(res.time, 10.0)
    assert res.cost[i] > res.cost[i - 1] + 1.0  # the new target's need appears at t = 10
    assert res.cost[-1] < 0.05 * res.cost[i]


# ------------------------------------------------------------ losses and reinforcements
def loss_scenario(**kw):
    targets = [(5, 5), (-5, 5), (0, -6), (6, -4), (-6, -4)]
    agents = [[4, 4], [-4, 4.5], [0.5, -5], [5, -5], [-5, -5], [0, 8]]
    return dfs.Scenario(
        grid(), [dfs.AgentGroup(agents, FP)], [dfs.Task("t", [dfs.Target(FP, p) for p in targets])],
        duration=60.0, **kw,
    )  # fmt: skip


@pytest.mark.slow
def test_a_lost_agents_target_is_covered_again_by_the_spare():
    sc = dfs.load_scenario("loss")
    assert [(e.time, list(e.lose)) for e in sc.events] == [(20.0, [2])]
    res = dfs.simulate(sc)
    i = np.searchsorted(res.time, 20.0)
    assert res.cost[i - 1] < 1e-6  # all covered before the loss
    assert res.cost[i] > 1.0  # the lost agent's target is uncovered
    assert res.cost[-1] < 1e-6  # and covered again by the end
    end = res.final_positions()
    assert np.linalg.norm(end[5] - [0, -6]) < 0.05  # by the spare agent
    assert res.final_status[2] == "lost"
    # the lost agent's track is kept up to its loss, then held
    np.testing.assert_allclose(end[2], res.positions[i - 1, 2], atol=0.1)
    assert (res.status[i:, 2] == LOST).all() and (res.status[:i, 2] == ACTIVE).all()
    assert (res.mode[i:, 2] == -1).all()


@pytest.mark.slow
def test_random_losses_are_seeded_and_reproducible():
    a = dfs.simulate(loss_scenario(random_losses=dfs.RandomLosses(0.02, seed=3)), duration=30.0)
    b = dfs.simulate(loss_scenario(random_losses=dfs.RandomLosses(0.02, seed=3)), duration=30.0)
    c = dfs.simulate(loss_scenario(random_losses=dfs.RandomLosses(0.02, seed=4)), duration=30.0)
    np.testing.assert_array_equal(a.status, b.status)
    lost_a = (a.status[-1] == LOST).sum()
    # 6 agents at rate 0.02/s for 30 s: P(lost) = 1 − e^(−0.6) ≈ 0.45 each
    assert 0 < lost_a < 6
    assert not np.array_equal(a.status, c.status)


@pytest.mark.slow
def test_reinforcements_join_and_agents_are_reassigned():
    a = dfs.Task("a", [dfs.Target(FP, (5.0, 5.0))])
    b = dfs.Task("b", [dfs.Target(FP, (-5.0, -5.0))])
    newcomer = dfs.AgentGroup([[-4.0, -6.0]], {"b": FP}, name="reinforcement")
    sc = dfs.Scenario(
        grid(0.2),
        [dfs.AgentGroup([[4.0, 4.0]], {"a": FP}), dfs.AgentGroup([[0.0, 0.0]], {"b": FP})],
        [a, b], duration=30.0,
        events=[dfs.Event(5.0, add=newcomer), dfs.Event(6.0, reassign=[1], tasks={"a": FP})],
    )  # fmt: skip
    res = dfs.simulate(sc)
    i = np.searchsorted(res.time, 5.0)
    assert (res.status[:i, 2] == PENDING).all() and np.isnan(res.positions[:i, 2]).all()
    assert (res.status[i:, 2] == ACTIVE).all()
    j = np.searchsorted(res.time, 6.0)
    assert res.membership[j - 1, 1, 1] and res.membership[j, 1, 0] and not res.membership[j, 1, 1]
    end = res.final_positions()
    assert np.linalg.norm(end[2] - [-5, -5]) < 0.05  # the newcomer takes task b's target
    assert res.task_cost[-1, 1] < 1e-6


# ------------------------------------------------------------ heterogeneous swarm
@pytest.mark.slow
def test_a_region_that_needs_wide_and_narrow_footprints():
    """The mixed swarm beats a swarm of the same size made of either kind alone."""
    sc = dfs.load_scenario("hetero")
    wide_group, narrow_group = sc.agents
    everyone = np.concatenate([wide_group.positions, narrow_group.positions])

    def costs(groups):
        res = dfs.simulate(dataclasses.replace(sc, agents=groups))
        return res.cost[0], res.cost[-1]

    mixed = costs(sc.agents)
    all_wide = costs([dataclasses.replace(wide_group, positions=everyone, headings=None)])
    all_narrow = costs([dataclasses.replace(narrow_group, positions=everyone, headings=None)])
    assert mixed[1] < 0.1 * mixed[0]
    assert mixed[1] < 0.5 * all_wide[1] and mixed[1] < 0.5 * all_narrow[1]


# ------------------------------------------------------------ oriented raster footprint
def camera(cell=0.1):
    """A forward-looking field of view: a wedge (±60°, 0.3–1.9 units) ahead of the agent."""
    u = np.linspace(-2, 2, 41)
    U, V = np.meshgrid(u, u[::-1])
    r, ang = np.hypot(U, V), np.arctan2(V, U)
    ramp = np.clip((r - 0.3) / 0.3, 0, 1) * np.clip((1.9 - r) / 0.3, 0, 1)
    return dfs.RasterFootprint(ramp * np.clip((np.pi / 3 - np.abs(ang)) / 0.3, 0, 1), cell, True)


@pytest.mark.slow
def test_an_oriented_camera_ends_facing_and_covering_its_target():
    sc = dfs.load_scenario("camera")
    fp = sc.footprints["camera"]
    assert fp.oriented and fp.values.shape == (41, 41)
    assert abs(sc.initial_headings[0] - math.pi) < 1e-3  # starts facing away
    res = dfs.simulate(sc)
    p, th = res.positions[-1, 0], res.headings[-1, 0]
    bearing = math.atan2(2.0 - p[1], 3.0 - p[0])
    assert abs(np.angle(np.exp(1j * (th - bearing)))) < math.radians(10)
    assert res.cost[-1] < 0.02 * res.cost[0]


def test_raster_footprint_reads_npy_and_greyscale_png(tmp_path):
    from PIL import Image

    img = (np.outer(np.hanning(9), np.hanning(9)) * 255).astype(np.uint8)
    Image.fromarray(img, mode="L").save(tmp_path / "fp.png")
    np.save(tmp_path / "fp.npy", img / 255.0)
    a = dfs.RasterFootprint.from_file(tmp_path / "fp.png", 0.2)
    b = dfs.RasterFootprint.from_file(tmp_path / "fp.npy", 0.2)
    np.testing.assert_allclose(a.values, b.values, atol=1e-12)
    assert a.peak == pytest.approx(1.0, abs=0.05)
    Image.fromarray(np.zeros((4, 4, 3), np.uint8), mode="RGB").save(tmp_path / "rgb.png")
    with pytest.raises(ValueError, match="greyscale"):
        dfs.load_raster(tmp_path / "rgb.png")


def test_raster_desired_field_from_an_image():
    img = np.zeros((20, 20))
    img[:10, 10:] = 1.0  # top-right quadrant of the picture
    region = dfs.RasterRegion(img, level=2.0)
    d = region.values(grid(0.5))
    X, Y = grid(0.5).mesh()
    assert d[(X > 1) & (Y > 1)].min() == pytest.approx(2.0)
    assert d[(X < -1) | (Y < -1)].max() == pytest.approx(0.0)


def test_summary_reports_each_groups_law_and_the_steps_that_ran():
    sc = dfs.load_scenario("hetero")
    res = dfs.simulate(sc, duration=1.0, record_every=4)
    assert res.steps == 20 and len(res.time) == 6
    s = res.summary()
    assert (s["steps"], s["record_every"], s["samples"]) == (20, 4, 6)
    wide, narrow = s["groups"]
    assert (wide["group"], narrow["group"]) == ("wide", "narrow")
    assert wide["gains"]["neighborhood"] == pytest.approx(2.0)
    assert narrow["gains"]["neighborhood"] == pytest.approx(1.2)
    # an override law object is what gets reported
    res = dfs.simulate(sc, law=dfs.PotentialLaw(beta=99.0), duration=0.1)
    assert res.summary()["gains"]["beta"] == pytest.approx(99.0)
