"""CoverageControl's default world, generated in dfswarm: the map's analytic masses, the mission
built from it, and (where coverage-control is installed) CoverageControl's own map."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.mission.worlds import GaussianWorld, coverage_control_world


def _one(mean, sigma, peak, size=256):
    return GaussianWorld(size, np.array([mean], float), np.array([sigma]), np.array([peak]),
                         np.array([[1.0, 1.0]]))  # fmt: skip


def test_a_feature_holds_its_peak_times_the_gaussian_mass_within_two_sigma():
    """Cut where the cell's midpoint lies beyond 2σ, a feature's cells sum to
    peak · P(|X| ≤ 2σ) = peak · (1 − e^(−2)) for a circular Gaussian; its central cell holds
    about peak / (2πσ²) per unit area."""
    w = _one((128.3, 121.7), 40.0, 7.5)
    m = w.importance(normalise=False)
    assert m.sum() == pytest.approx(7.5 * (1 - math.exp(-2.0)), rel=2e-3)
    assert m[128, 121] == pytest.approx(7.5 / (2 * math.pi * 40.0**2), rel=1e-3)
    assert w.importance().max() == 1.0  # normalised by the maximum, as pNorm = 1
    far = np.hypot(*np.meshgrid(np.arange(256) + 0.5 - 128.3, np.arange(256) + 0.5 - 121.7,
                                indexing="ij"))  # fmt: skip
    assert np.all(m[far > 80.0 + 1e-9] == 0.0) and np.all(m[far < 79.0] > 0.0)


def test_the_draw_is_seeded_and_the_robots_do_not_move_the_features():
    a, b = coverage_control_world(32, seed=4), coverage_control_world(128, seed=4)
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.peaks, b.peaks)
    assert a.starts.shape == (32, 2) and b.starts.shape == (128, 2)
    assert not np.array_equal(coverage_control_world(32, seed=5).means, a.means)
    assert (a.sigmas >= 40).all() and (a.sigmas <= 50).all()
    assert (a.peaks >= 6).all() and (a.peaks <= 10).all()
    assert (a.starts > 0).all() and (a.starts < 1024).all()
    with pytest.raises(ValueError, match="robots"):
        coverage_control_world(0)


def test_the_mission_desires_the_map_cell_for_cell():
    w = coverage_control_world(5, seed=1, size=96, features=4, sigma=(8.0, 10.0))
    sc = w.scenario("lloyd", duration=3.0)
    assert sc.grid.shape == (96, 96) and sc.grid.dx == 1.0 and sc.dt == 1.0
    desired = sc.fields(sc.initial_positions).desired[0]
    np.testing.assert_allclose(desired, w.importance(), rtol=0, atol=1e-12)
    res = dfs.simulate(sc)  # a speed limit of 5 m/s, as CoverageControl's robots
    step = np.linalg.norm(np.diff(res.positions, axis=0), axis=2)
    assert step.max() <= 5.0 + 1e-9 and step.max() > 1.0


_CC = """
import json, sys, types
import numpy as np
sys.modules.setdefault("torchvision", types.ModuleType("torchvision"))  # an unused import
from coverage_control import _core
from dfswarm.mission.worlds import coverage_control_world
w = coverage_control_world(8, seed=2)
p = _core.Parameters()
p.pNumRobots = 8
bnd = _core.BNDVector([_core.BivariateNormalDistribution(np.array(m), float(s), float(k))
                       for m, s, k in zip(w.means, w.sigmas, w.peaks)])
env = _core.CoverageSystem(p, bnd, _core.PointVector([np.array(q) for q in w.starts]))
cc = np.array(env.GetWorldMap())
print(json.dumps({"diff": float(np.abs(cc - w.importance()).max()), "shape": cc.shape,
                  "objective": env.GetObjectiveValue()}))
"""


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("coverage_control") is None,
                    reason="coverage-control is not installed")  # fmt: skip
def test_coverage_controls_own_map_and_objective_agree():
    """CoverageControl, given the same features, computes the same map (it works in float32:
    ~1e-3 of the maximum) and scores the start as dfswarm's locational cost does."""
    from dfswarm.core.voronoi import locational_cost

    out = subprocess.run([sys.executable, "-c", _CC], capture_output=True, text=True, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["shape"] == [1024, 1024]
    assert got["diff"] < 3e-3
    w = coverage_control_world(8, seed=2)
    h = locational_cost(w.grid, w.starts, w.importance())
    assert got["objective"] == pytest.approx(h, rel=1e-3)
