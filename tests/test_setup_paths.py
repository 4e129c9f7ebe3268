"""What ``simulate()`` does besides the steps, made cheap without changing a bit.

* a raster region's D* is SciPy's bilinear ``RegularGridInterpolator`` on the grid's mesh,
  bit for bit, with each axis' indices found once (and the image itself on its own lattice);
* the switching law's "demand within R/2" test (the cruise rule) gives the answers of a k-d
  tree over every demand cell, from a tree over the demand set's edge cells only;
* the recorder keeps a sample's targets while none can change (500 fixed targets cost a
  thousand-agent run milliseconds a sample), and still records edits, late and moving targets.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.spatial import cKDTree

import dfswarm as dfs
from dfswarm.core.tasks import RasterRegion
from dfswarm.mission.worlds import coverage_control_world
from dfswarm.sim.laws.switching import _DemandIndex


def _scipy_values(region: RasterRegion, grid: dfs.Grid) -> np.ndarray:
    """The raster's D* by SciPy's interpolator on every cell centre (the reference)."""
    # a writeable copy (the region's image is read-only, and SciPy evaluates a read-only
    # array on another path, with other roundings)
    img = np.array(region.image, float)[::-1, :].T
    (x0, x1), (y0, y1) = region.bounds or grid.bounds
    m, n = img.shape
    xs = x0 + (np.arange(m) + 0.5) * (x1 - x0) / m
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    f = RegularGridInterpolator((xs, ys), img, method="linear", bounds_error=False,
                                fill_value=None)  # fmt: skip
    X, Y = grid.mesh()
    inside = (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
    v = f(np.column_stack([X.ravel(), Y.ravel()])).reshape(grid.shape)
    return region.level * np.where(inside, np.clip(v, 0.0, None), 0.0)


@pytest.mark.parametrize("seed", range(6))
def test_raster_values_are_scipys_interpolation_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for k in range(8):
        grid = dfs.Grid(((-3.0, rng.uniform(-2, 9)), (1.0, rng.uniform(2, 8))),
                        rng.uniform(0.05, 0.5))  # fmt: skip
        img = rng.normal(size=tuple(rng.integers(2, 40, 2)))
        bounds = None if k % 3 == 0 else ((rng.uniform(-4, 0), rng.uniform(1, 9)),
                                          (rng.uniform(0, 2), rng.uniform(3, 9)))  # fmt: skip
        region = RasterRegion(img, rng.uniform(0.1, 3.0), bounds)
        np.testing.assert_array_equal(region.values(grid), _scipy_values(region, grid))


def test_raster_on_its_own_lattice_is_the_image_and_scipys_values():
    world = coverage_control_world(4, seed=1, size=96)
    grid = world.grid
    img = world.importance()[:, ::-1].T  # the mission's image: one pixel per cell
    region = RasterRegion(img)
    got = region.values(grid)
    np.testing.assert_array_equal(got, _scipy_values(region, grid))
    np.testing.assert_array_equal(got, world.importance())
    assert got.max() == 1.0 and np.mean(got > 0) > 0.1


def _full_tree_answer(grid, pos, points, bound):
    i, j = np.nonzero(pos)
    tree = cKDTree(np.column_stack([grid.xs[i], grid.ys[j]]))
    return np.isfinite(tree.query(points, distance_upper_bound=bound)[0])


@pytest.mark.parametrize("shape", ["random", "disk", "holed"])
def test_demand_index_answers_as_a_tree_of_every_demand_cell(shape):
    rng = np.random.default_rng({"random": 0, "disk": 1, "holed": 2}[shape])
    checked = hits = 0
    for _ in range(25):
        nx, ny = rng.integers(1, 50, 2)
        h = rng.uniform(0.05, 2.0)
        grid = dfs.Grid(((-1.0, -1.0 + nx * h), (2.0, 2.0 + ny * h)), h)
        if shape == "random":
            pos = rng.random(grid.shape) < rng.uniform(0.02, 0.98)
        else:
            X, Y = grid.mesh()
            c = rng.uniform(-1.0, -1.0 + nx * h), rng.uniform(2.0, 2.0 + ny * h)
            pos = (X - c[0]) ** 2 + (Y - c[1]) ** 2 < (rng.uniform(0.1, 0.6) * nx * h) ** 2
            pos = ~pos if shape == "holed" else pos
        if not pos.any():
            continue
        pts = np.column_stack([rng.uniform(-1.0, -1.0 + nx * h, 150),
                               rng.uniform(2.0, 2.0 + ny * h, 150)])  # fmt: skip
        pts[:15] = np.column_stack([grid.xs[rng.integers(0, nx, 15)],
                                    grid.ys[rng.integers(0, ny, 15)]])  # cell centres  # fmt: skip
        index = _DemandIndex(grid, pos)
        for r in (0.1, 0.5, 0.72, 1.0, 3.3, 10.0):
            bound = r * h * (1 + 1e-12)
            want = _full_tree_answer(grid, pos, pts, bound)
            np.testing.assert_array_equal(index.near(pts, bound), want)
            for few in (pts[:1], pts[10:17], pts[100:116]):  # the path for a few points
                np.testing.assert_array_equal(index.near(few, bound),
                                              _full_tree_answer(grid, pos, few, bound))  # fmt: skip
            checked += want.size
            hits += int(want.sum())
    assert 0 < hits < checked  # both answers occur


def test_recorded_targets_follow_edits_moves_and_schedules():
    """The recorder keeps a sample's targets while they cannot change; a move, a target that
    appears late and a moving one are still recorded where and when they are."""
    from dfswarm.core.tasks import Schedule, Target
    from dfswarm.sim.recorder import Recorder

    grid = dfs.Grid(((-5.0, 5.0), (-5.0, 5.0)), 0.1)
    fp = dfs.GaussianFootprint(1.0, 0.5, 1.0)
    task = dfs.Task("t", [Target(fp, (1.0, 1.0)), Target(fp, (0.0, -2.0))])
    sc = dfs.Scenario(grid, [dfs.AgentGroup(np.array([[0.0, 0.0], [3.0, -3.0]]), fp)], [task],
                      dt=0.1, duration=1.0)  # fmt: skip
    sim = dfs.Simulator(sc, threads=1)
    rec = Recorder(1)
    state = sim.reset()
    for k in range(10):
        if k == 2:  # the first samples' targets were fixed: the move must still show
            sim.move_target(0, 0, (-1.0, -1.5))
        if k == 4:
            sim.add_target(0, Target(fp, (-2.0, 2.0), schedule=Schedule(appear=0.55)))
        if k == 7:
            sim.add_target(0, Target(fp, (2.0, 0.0), velocity=(0.5, 0.0)))
        rec.record(sim, state, sim.evaluate(state))
        state, _ = sim.step(state)
    res = rec.result(sim)
    tp = res.target_positions
    np.testing.assert_array_equal(tp[:2, 0], np.tile([1.0, 1.0], (2, 1)))
    np.testing.assert_array_equal(tp[2:, 0], np.tile([-1.0, -1.5], (8, 1)))
    np.testing.assert_array_equal(tp[:, 1], np.tile([0.0, -2.0], (10, 1)))
    assert np.isnan(tp[:6, 2]).all() and (tp[6:, 2] == [-2.0, 2.0]).all()
    assert np.isnan(tp[:7, 3]).all()
    np.testing.assert_allclose(tp[7:, 3, 0], 2.0 + 0.5 * res.time[7:], rtol=0, atol=1e-12)
