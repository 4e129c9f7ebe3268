"""Disks with one parameter row per agent (core/disk_rows.py) against one kernel call per
agent: the same bits, from the serial and the parallel variant of each kernel (the parallel one
over several bands of rows or blocks of agents, whatever the machine's core count)."""

from __future__ import annotations

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core import disk_rows, kernels, splat
from dfswarm.core.footprints import DISK, DiskFootprint

GRID = dfs.Grid(((-6.0, 5.0), (-4.0, 7.0)), 0.05)  # 220 × 220 cells, origin off the cells


def _disks(n: int, seed: int):
    rng = np.random.default_rng(seed)
    h = GRID.dx
    fps = [DiskFootprint(amplitude=float(rng.uniform(0.2, 3.0)),
                         radius=float(rng.uniform(0.1, 2.5)),
                         edge=float(rng.uniform(h, 6 * h))) for _ in range(n)]  # fmt: skip
    rows = np.array([fp.params(h) for fp in fps])
    # some agents partly or wholly off the grid, two on the same spot
    pos = np.column_stack([rng.uniform(-7.5, 6.5, n), rng.uniform(-5.5, 8.5, n)])
    pos[1] = pos[0]
    return fps, rows, np.ascontiguousarray(pos)


@pytest.mark.parametrize("variant", ["serial", "parallel"])
def test_row_splat_is_one_splat_per_agent_in_order(variant):
    fps, rows, pos = _disks(40, seed=1)
    x0, y0 = GRID.origin
    want = np.zeros(GRID.shape)
    for fp, p in zip(fps, pos, strict=True):
        prm = np.ascontiguousarray(fp.params(GRID.dx))
        splat.splat(DISK, prm, np.zeros((1, 1)), p[None].copy(), np.zeros(1), x0, y0, GRID.dx,
                    GRID.dy, want)  # fmt: skip
    got = np.zeros(GRID.shape)
    bands = np.array([0, 37, 110, 111, 220])  # uneven bands, one of a single row
    kernel = getattr(disk_rows._splat_disks, variant)
    kernel(rows, pos, x0, y0, GRID.dx, GRID.dy, got, bands)
    assert want.any() and np.array_equal(got, want)
    again = np.zeros(GRID.shape)
    disk_rows.splat_disks(rows, pos, x0, y0, GRID.dx, GRID.dy, again)  # the bands it picks
    assert np.array_equal(again, want)


@pytest.mark.parametrize("variant", ["serial", "parallel"])
@pytest.mark.parametrize("radius", [0.0, 1.7])
def test_row_integrals_are_each_agents_own(variant, radius):
    fps, rows, pos = _disks(70, seed=2)  # more than one block of 64 agents
    rng = np.random.default_rng(3)
    W = rng.normal(size=GRID.shape)
    E = rng.normal(size=GRID.shape)
    x0, y0 = GRID.origin
    want = np.zeros((len(fps), 5))
    for a, fp in enumerate(fps):
        prm = np.ascontiguousarray(fp.params(GRID.dx))
        kernels.local(DISK, prm, np.zeros((1, 1)), pos[a][None].copy(), np.zeros(1), x0, y0,
                      GRID.dx, GRID.dy, W, E, radius, want[a][None])  # fmt: skip
    got = np.zeros_like(want)
    kernel = getattr(disk_rows.local_disks, variant)
    kernel(rows, pos, x0, y0, GRID.dx, GRID.dy, W, E, radius, got)
    assert np.abs(want[:, 3]).max() > 0 and np.array_equal(got, want)


def test_an_altitude_mission_binds_its_cameras_as_one_row_group():
    sim = dfs.Simulator(dfs.load_scenario("aerial"), threads=1)
    state = sim.reset()
    for _ in range(40):  # two climb, two descend
        state, _ = sim.step(state)
    sim.evaluate(state)
    (grp,) = sim.engine.groups
    assert grp.rows is not None and grp.rows.shape == (4, disk_rows.ROW)
    # each row is that agent's member at its altitude, and the altitudes differ by now
    h = min(sim.grid.dx, sim.grid.dy)
    (camera,) = sim.scenario.agents[0].task_footprints(sim.scenario.tasks[0].name).values()
    for row, agent in zip(grp.rows, grp.agents, strict=True):
        z = float(state.altitudes[agent])
        assert np.array_equal(row, camera.member(z, h).params(h))
    assert len({tuple(r) for r in grp.rows}) == 4
