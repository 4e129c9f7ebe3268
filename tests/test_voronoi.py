"""The compiled Voronoi labelling and cell sums: exactly brute force and NumPy's bincount.

The reference is the plain way: every cell against every agent, ``argmin`` of the squared
distances (the lowest index on ties), then weighted ``bincount`` over the flat grid, the
previous implementation's sums. Positions on integers and half-integers put many cell centres
at exactly equal distances from two or more agents; agents off the grid, duplicated agents and
grids that are no multiple of the block and tile sizes are among the cases.
"""

from __future__ import annotations

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core import jit
from dfswarm.core.grid import Grid
from dfswarm.core.voronoi import locational_cost, nearest_labels, voronoi_cells


def _reference(grid, p, phi, positive):
    X, Y = grid.mesh()
    c = np.column_stack([X.ravel(), Y.ravel()])
    d2 = (c[:, 0, None] - p[None, :, 0]) ** 2 + (c[:, 1, None] - p[None, :, 1]) ** 2
    label = np.argmin(d2, axis=1)
    ties = int(np.sum(np.sum(d2 == d2.min(axis=1)[:, None], axis=1) > 1))
    f = phi.ravel()
    keep = f > 0 if positive else np.ones(f.size, bool)
    lab, cc, w = label[keep], c[keep], f[keep] * grid.cell_area
    n = len(p)
    mass = np.bincount(lab, weights=w, minlength=n)
    mx = np.bincount(lab, weights=w * cc[:, 0], minlength=n)
    my = np.bincount(lab, weights=w * cc[:, 1], minlength=n)
    cost = np.bincount(lab, weights=w * np.sum((cc - p[lab]) ** 2, axis=1), minlength=n)
    return label, mass, mx, my, cost, ties


def _case(rng, grid, n):
    """Agents on the cells' corners and centres (ties), some off the grid, one duplicated."""
    (x0, x1), (y0, y1) = grid.bounds
    half = rng.integers(0, 2, (n, 2)) * 0.5
    p = np.column_stack([rng.integers(int(x0) - 10, int(x1) + 10, n),
                         rng.integers(int(y0) - 10, int(y1) + 10, n)]) + half  # fmt: skip
    if n > 2:
        p[-1] = p[0]  # the same place twice: the lower index keeps every cell
    phi = rng.random(grid.shape) * (rng.random(grid.shape) < 0.7)  # zeros: no demand there
    phi[: grid.nx // 3] = 0.0  # a band with no demand at all
    return p, phi


GRIDS = [Grid(((0.0, 70.0), (0.0, 45.0)), 1.0), Grid(((-3.0, 150.0), (10.0, 141.0)), 1.0)]


@pytest.mark.parametrize("positive", [False, True])
@pytest.mark.parametrize("grid", GRIDS, ids=["70x45", "153x131"])
def test_labels_and_sums_equal_brute_force_and_bincount_bit_for_bit(grid, positive):
    rng = np.random.default_rng(11)
    ties = 0
    for n in (1, 2, 5, 16, 17, 60, 300):
        for _ in range(3):
            p, phi = _case(rng, grid, n)
            label, mass, mx, my, cost, t = _reference(grid, p, phi, positive)
            ties += t
            cells = voronoi_cells(grid, p, phi, positive=positive)
            np.testing.assert_array_equal(cells.label, label)
            np.testing.assert_array_equal(nearest_labels(grid, p), label)
            np.testing.assert_array_equal(cells.mass, mass)
            np.testing.assert_array_equal(cells.cost, cost)
            with np.errstate(invalid="ignore", divide="ignore"):
                want = np.column_stack([mx, my]) / mass[:, None]
            has = mass > 0
            np.testing.assert_array_equal(cells.centroid[has], want[has])
            assert np.isnan(cells.centroid[~has]).all()
    assert ties > 1000  # the cases do exercise the tie rule


def test_off_grid_agents_and_scipy_agree_on_the_nearest_distance():
    """SciPy's k-d tree (a reader this project did not write) finds the same nearest distance
    for every cell, and the same agent wherever that agent is the only nearest."""
    from scipy.spatial import cKDTree

    grid = Grid(((0.0, 200.0), (0.0, 130.0)), 0.5)
    rng = np.random.default_rng(5)
    p = rng.uniform(-60.0, 260.0, (400, 2))  # many outside the domain
    X, Y = grid.mesh()
    c = np.column_stack([X.ravel(), Y.ravel()])
    dist, idx = cKDTree(p).query(c)
    label = nearest_labels(grid, p)
    mine = np.hypot(c[:, 0] - p[label, 0], c[:, 1] - p[label, 1])
    np.testing.assert_allclose(mine, dist, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(label, idx)  # continuous positions: no ties


def test_bad_positions_are_refused():
    grid = GRIDS[0]
    with pytest.raises(ValueError, match="at least one agent, all finite"):
        voronoi_cells(grid, np.zeros((0, 2)), np.ones(grid.shape))
    with pytest.raises(ValueError, match="all finite"):
        voronoi_cells(grid, [[1.0, np.nan]], np.ones(grid.shape))
    assert np.isnan(locational_cost(grid, [[np.nan, 0.0]], np.ones(grid.shape)))


@pytest.mark.skipif(jit.MAX_THREADS < 2, reason="needs at least 2 cores")
def test_one_thread_and_all_threads_give_the_same_bits():
    grid = Grid(((0.0, 300.0), (0.0, 200.0)), 1.0)  # five bands of rows
    rng = np.random.default_rng(2)
    p = rng.uniform(0.0, 300.0, (90, 2))
    phi = rng.random(grid.shape)
    out = []
    for th in (1, jit.MAX_THREADS):
        jit.use_threads(th)
        assert jit.parallel_now() == (th > 1)
        out.append(voronoi_cells(grid, p, phi, positive=True))
    jit.use_threads(jit.MAX_THREADS)
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(jit.MAX_THREADS < 2, reason="needs at least 2 cores")
def test_lloyd_runs_the_same_on_one_thread_and_all(monkeypatch):
    monkeypatch.setattr(jit, "PARALLEL_WORK", 0)  # this small grid through the parallel loop
    from test_baselines import START, _mission

    sc = _mission("lloyd", START, lloyd_gain=4.0, duration=2.0)
    runs = [dfs.simulate(sc, threads=th) for th in (1, jit.MAX_THREADS)]
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)
    assert not np.array_equal(runs[0].positions[0], runs[0].positions[-1])
