"""The benchmark's new kinds of mission at a small size: fast paths against the reference.

* full demand (issue 12): E > 0 over 65 % of Q, every agent in potential-field mode;
* CoverageControl-like (issue 14): a map of 32 Gaussian features as a raster region;
* disk and raster footprints through their flat-inside / row-interpolated kernels;
* the coarser far fields (c = 4, 8) chosen for few agents on large grids, within 1 % of the
  direct sum per agent;
* the Eq. 15 kernel is one function, used by NumPy and the compiled kernels alike.
"""

from __future__ import annotations

import statistics

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.apps import bench
from dfswarm.core import pf_kernels as kernels
from dfswarm.core.engine import Engine, Slot
from dfswarm.core.pfkernel import pf_weight, pf_weight_masked
from dfswarm.core.potential_fft import PotentialFFT, best_coarsening
from dfswarm.sim.laws import POTENTIAL
from test_fast_paths import _density, _direct, _points


def _both(case, pf_method="direct"):
    out = []
    for backend in ("fast", "reference"):
        eng = Engine(case.grid, [case.task], backend=backend, pf_method=pf_method)
        eng.bind([Slot(a, 0, case.footprint) for a in range(case.n)])
        fs = eng.evaluate(case.positions, np.zeros(case.n), 0.0)
        law = case.law()
        u, _, st = law.step(law.init(case.n), fs, np.arange(case.n))
        out.append((fs.cost, u, st.mode, fs))
    return out


@pytest.mark.parametrize("law", ["switching", "potential", "gradient"])
def test_full_demand_case_fast_matches_reference(law):
    case = bench.full_demand_case("fd", law, 30, 80, 20.0, 8, 8, origin=-10.0)
    (c, u, mode, fs), (rc, ru, rmode, _) = _both(case)
    assert np.mean(fs.error[0] > 0) >= 0.6  # demand over ≥ 60 % of Q
    if law == "switching":
        assert (mode == POTENTIAL).all()  # every agent in potential-field mode
    assert c == pytest.approx(rc, rel=1e-10)
    np.testing.assert_array_equal(mode, rmode)
    np.testing.assert_allclose(u, ru, rtol=0, atol=1e-9 * np.max(np.abs(ru)))


@pytest.mark.parametrize("law", ["switching", "gradient"])
def test_coverage_like_case_fast_matches_reference(law):
    case = bench.coverage_case("cc", law, 12, cells=96)
    for pf_method, tol in (("direct", 1e-9), ("fft", 1e-2)):
        (c, u, mode, _), (rc, ru, rmode, _) = _both(case, pf_method)
        assert c == pytest.approx(rc, rel=1e-10)
        np.testing.assert_array_equal(mode, rmode)
        err = np.linalg.norm(u - ru, axis=1) / np.maximum(np.linalg.norm(ru, axis=1), 1e-300)
        assert err.max() < tol


def test_coverage_map_is_seeded_and_has_32_features_worth_of_structure():
    a = bench.gaussian_features(128, 32, 7)
    b = bench.gaussian_features(128, 32, 7)
    np.testing.assert_array_equal(a, b)
    assert a.max() == pytest.approx(1.0) and a.min() > 0.0
    assert not np.array_equal(a, bench.gaussian_features(128, 32, 8))


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["disk", "raster"])
def test_disk_and_raster_cases_fast_match_reference(shape):
    case = bench.footprint_case("fp", shape, 12, 2)
    (c, u, mode, _), (rc, ru, rmode, _) = _both(case)
    assert c == pytest.approx(rc, rel=1e-10)
    np.testing.assert_array_equal(mode, rmode)
    np.testing.assert_allclose(u, ru, rtol=0, atol=1e-9 * np.max(np.abs(ru)))


@pytest.mark.parametrize("coarsen", [4, 8])
def test_coarser_far_fields_are_within_one_percent_of_the_direct_sum(coarsen):
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.05)  # 400² cells
    P = PotentialFFT(g, 1.0, 1e-6, coarsen=coarsen)
    worst = 0.0
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        rho = _density(g, rng)
        pos = _points(g, rng, 30)
        d = _direct(g, rho, pos)
        err = np.linalg.norm(P(rho, pos) - d, axis=1) / np.linalg.norm(d, axis=1)
        worst = max(worst, float(err.max()))
    assert 1e-8 < worst < 1e-2


def test_few_agents_on_a_large_grid_get_a_coarser_far_field():
    g = dfs.Grid(((0.0, 1024.0), (0.0, 1024.0)), 1.0)
    assert best_coarsening(g, 32) > best_coarsening(g, 10_000) == 2


def test_the_eq15_kernel_is_one_function_for_numpy_and_the_compiled_kernels():
    rng = np.random.default_rng(0)
    qx, qy, rho = rng.normal(size=50), rng.normal(size=50), rng.random(50)
    p = np.array([[0.1, -0.2]])
    out = np.zeros((1, 2))
    kernels.pf_direct(p, qx, qy, rho, 0.7, 1e-3, out)
    ox, oy = qx - p[0, 0], qy - p[0, 1]
    w = pf_weight_masked(rho, ox * ox + oy * oy, 0.7, 1e-3)
    np.testing.assert_allclose(out[0], [np.sum(w * ox), np.sum(w * oy)], rtol=1e-13)
    # the formula itself: γ_PF ρ / (d (γ_D + γ_PF² d²)) at d = 2
    assert pf_weight(1.0, 4.0, 0.5, 0.1) == pytest.approx(0.5 / (2.0 * (0.1 + 0.25 * 4.0)))
    assert pf_weight_masked(1.0, np.array([0.0]), 1.0, 1e-6)[0] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("law", bench.LAW_NAMES)
def test_every_benchmarked_law_is_checked_against_the_dense_step(law):
    """Each law `dfswarm bench` times has a dense reference, and on a small paper-like case
    the bench's own check columns show that the two steps agree."""
    case = bench.make_case("tiny", law, 5, 64, 20.0, 8, 1, origin=-10.0)
    row = bench.run_case(case, 30.0, {}, lambda *a: None, threads=1)
    assert row["dense_s"] > 0  # the dense reference ran and was timed
    assert row["check_u_rel"] < 1e-9
    assert row["check_modes_agree"] == 1.0
    assert row["check_cost_rel"] < 1e-10


def test_switching_law_gives_the_same_bits_with_descent_only_where_needed(monkeypatch):
    """From SPLIT_LOCAL agents on, the switching law asks −∂J/∂p only of the agents its rule
    sends to the gradient law: commands, turns and modes equal those of one call for all."""
    from dfswarm.sim.laws import switching

    case = bench.paper_case("split", "switching", 80, 3)
    eng = Engine(case.grid, [case.task])
    eng.bind([Slot(a, 0, case.footprint) for a in range(case.n)])
    fs = eng.evaluate(case.positions, np.zeros(case.n), 0.0)
    law = case.law()
    out = []
    for split in (10**9, 1):
        monkeypatch.setattr(switching, "SPLIT_LOCAL", split)
        out.append(law.step(law.init(case.n), fs, np.arange(case.n)))
    (u1, t1, s1), (u2, t2, s2) = out
    assert 0 < np.sum(s1.mode == POTENTIAL) < case.n  # both modes present
    np.testing.assert_array_equal(u1, u2)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(s1.mode, s2.mode)


def test_single_precision_taper_of_the_near_sum_is_the_numpy_one():
    """The near sum's float32 copy of the taper polynomial agrees with the one definition the
    far kernel is built from (a mismatch would break the kernel's partition of unity)."""
    from dfswarm.core.pfkernel import taper_weight

    t = np.linspace(0.0, 1.0, 1001)
    got = np.array([kernels._taper_weight32(np.float32(v)) for v in t], dtype=float)
    np.testing.assert_allclose(got, taper_weight(t), rtol=0, atol=2e-6)
    assert got[0] == 1.0 and got[-1] == 0.0


def test_coverage_case_is_the_mission_of_coverage_controls_world():
    """The bench's CoverageControl-like case is the mission a user gets from the world: its
    starts, its map as D*, the law at its default settings, 5 m/s, steps of 1 s for 200 s."""
    from dfswarm.mission.worlds import coverage_control_world
    from dfswarm.sim.laws import make_law

    case = bench.coverage_case("cc", "switching", 6, cells=128, seed=3)
    world = coverage_control_world(6, 3, size=128)
    sc = case.scenario()
    np.testing.assert_array_equal(case.positions, world.starts)
    np.testing.assert_array_equal(sc.initial_positions, world.starts)
    fs = sc.fields(sc.initial_positions)
    np.testing.assert_array_equal(fs.desired[0], world.importance())
    assert sc.laws()[0] == make_law("switching")  # every gain at its default
    assert case.law() == make_law("switching")  # what the profiles and checks use
    assert (sc.dt, sc.duration, sc.record_every) == (1.0, 200.0, 1)
    assert sc.agents[0].max_speed == 5.0


def test_bench_times_the_whole_mission_through_simulate_when_it_fits():
    """With budget to spare, the simulate() column is the mission's own run (every step,
    recorded as the mission says) and its ratio is against the same steps by Simulator.step."""
    case = bench.coverage_case("cc", "switching", 3, cells=64, seed=1)
    row = bench.time_simulate(case, step_s=1e-3, budget=1e3, reps=1, max_reps=1)
    assert row["sim_steps"] == 200 and row["sim_record_every"] == 1
    assert row["sim_s"] > 0 and row["steploop_s"] > 0
    assert row["sim_ratio"] == pytest.approx(row["sim_s"] / row["steploop_s"])
    # a short run: pairs are added while they take under `spend` s, the ratio their median
    more = bench.time_simulate(case, step_s=1e-3, budget=1e3, reps=2, max_reps=5, spend=60.0)
    assert more["sim_reps"] == len(more["sim_pair_ratios"]) == 5
    assert more["sim_ratio"] == statistics.median(more["sim_pair_ratios"])
    few = bench.time_simulate(case, step_s=1e-3, budget=1e3, reps=2, max_reps=5, spend=0.0)
    assert few["sim_reps"] == 2
    told = bench.time_simulate(case, step_s=1.0, budget=5.0, reps=1, max_reps=1, steps=25)
    assert told["sim_steps"] == 25  # as many steps as asked, whatever the budget
    cut = bench.time_simulate(case, step_s=1.0, budget=5.0, reps=1)
    assert cut["sim_steps"] == 10  # a slow step: the run is cut, to no fewer than 10 steps
