"""Incremental evaluation (only the tiles where D changed) gives the bits of a full one.

An engine with reused buffers recomputes only the tiles that moved DFs reach; a fresh engine
evaluates everything. On random moves of some agents (few, many, none, leaving and entering
the domain, two footprints, a weighting σ, a penalty power ≠ 2), every field, J and the count
of cells with ρ > 0 must be equal, not close — and the incremental path must really be taken.
"""

from __future__ import annotations

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.apps import bench
from dfswarm.core.engine import Engine, Slot
from dfswarm.core.tasks import HingePenalty, RasterRegion, Target, Task


def _task(grid, rng, power=2.0, sigma=1.0):
    img = bench.gaussian_features(64, 8, int(rng.integers(1000)))
    fp = dfs.GaussianFootprint(1.0, 1.5, 3.0)
    tgt = Target(fp, (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))))
    return Task("t", [tgt], [RasterRegion(0.6 * img, 1.0)], penalty=HingePenalty(power),
                sigma=sigma)  # fmt: skip


def _assert_same(fs, ref):
    for k in range(len(ref.error)):
        np.testing.assert_array_equal(fs.current[k], ref.current[k])
        np.testing.assert_array_equal(fs.error[k], ref.error[k])
        np.testing.assert_array_equal(fs.descent_weight(k), ref.descent_weight(k))
        np.testing.assert_array_equal(fs.density(k), ref.density(k))
    np.testing.assert_array_equal(fs.task_cost, ref.task_cost)
    assert fs.positive == ref.positive


@pytest.mark.parametrize("power,weighted", [(2.0, False), (3.0, True)])
def test_incremental_evaluation_is_bit_identical_to_a_full_one(power, weighted):
    rng = np.random.default_rng(int(power) + 10 * weighted)
    grid = dfs.Grid(((-10.0, 10.0), (-8.0, 8.0)), 0.1)  # 200 × 160 cells, partial edge tiles
    X, Y = grid.mesh()
    sigma = 1.0 + 0.5 * np.sin(X) * np.cos(Y) ** 2 if weighted else 1.0
    tasks = [_task(grid, rng, power, sigma), _task(grid, rng, power, sigma)]
    small, large = dfs.GaussianFootprint(1.0, 0.6, 1.2), dfs.GaussianFootprint(0.8, 1.0, 2.0)
    n = 40
    slots = [Slot(a, a % 2, small if a % 3 else large) for a in range(n)]
    slots += [Slot(a, 1 - a % 2, large, 0.5) for a in range(0, n, 5)]  # two tasks, one agent
    inc = Engine(grid, tasks, reuse_buffers=True, threads=1)
    inc.bind(slots)
    pos = np.column_stack([rng.uniform(-9, 9, n), rng.uniform(-7, 7, n)])
    th = np.zeros(n)
    inc.evaluate(pos, th)
    taken = 0
    for step in range(12):
        if step == 5:
            moved = np.zeros(n, bool)  # nothing moved
        else:
            moved = rng.random(n) < 0.3
            if step % 2:  # a few agents: the incremental path
                moved = np.isin(np.arange(n), rng.choice(n, 2, replace=False))
        pos = pos.copy()
        pos[moved] += rng.normal(0.0, 0.4, (moved.sum(), 2))
        pos[moved & (rng.random(n) < 0.2)] += 9.0  # some leave the domain, some come back
        pos[(pos[:, 0] > 15.0)] -= 9.0
        fs = inc.evaluate(pos, th)
        taken += inc.last_dirty < 1.0
        ref_engine = Engine(grid, tasks, threads=1)
        ref_engine.bind(slots)
        _assert_same(fs, ref_engine.evaluate(pos, th))
    assert taken >= 6  # the incremental path was taken on the steps that move a few agents
    assert inc.last_dirty < 1.0


def test_a_new_binding_or_new_tasks_start_from_a_full_evaluation():
    rng = np.random.default_rng(5)
    grid = dfs.Grid(((0.0, 12.8), (0.0, 12.8)), 0.1)
    tasks = [_task(grid, rng)]
    fp = dfs.GaussianFootprint(1.0, 0.5, 1.0)
    pos = rng.uniform(1, 11, (6, 2))
    eng = Engine(grid, tasks, reuse_buffers=True, threads=1)
    eng.bind([Slot(a, 0, fp) for a in range(6)])
    eng.evaluate(pos, np.zeros(6))
    eng.bind([Slot(a, 0, fp) for a in range(5)])  # agent 5 lost
    fs = eng.evaluate(pos, np.zeros(6))
    assert eng.last_dirty == 1.0
    ref = Engine(grid, tasks, threads=1)
    ref.bind([Slot(a, 0, fp) for a in range(5)])
    _assert_same(fs, ref.evaluate(pos, np.zeros(6)))
    new = [_task(grid, rng)]
    eng.set_tasks(new)
    fs = eng.evaluate(pos, np.zeros(6))
    assert eng.last_dirty == 1.0
    ref = Engine(grid, new, threads=1)
    ref.bind([Slot(a, 0, fp) for a in range(5)])
    _assert_same(fs, ref.evaluate(pos, np.zeros(6)))


@pytest.mark.parametrize("c", [2, 3, 4, 8])
def test_spreading_updated_on_changed_tiles_is_bit_identical_to_a_full_one(c):
    """The far field's coarse masses, brought up to date where ρ changed (marked tiles, edge
    tiles included), equal a spreading of the new ρ from scratch."""
    from dfswarm.core import pf_kernels
    from dfswarm.core.fieldpass import tiles_of
    from dfswarm.core.potential_fft import PotentialFFT

    rng = np.random.default_rng(c)
    grid = dfs.Grid(((0.0, 25.3), (0.0, 19.7)), 0.1)  # 253 × 197 cells
    P = PotentialFFT(grid, 1.0, 1e-6, coarsen=c)
    tiles = tiles_of(grid.shape)
    rho = rng.random(grid.shape) * (rng.random(grid.shape) < 0.7)
    tmp, out = np.zeros((P.nodes[0], grid.ny)), np.zeros(P.nodes)
    pf_kernels.anterpolate_cubic(rho, c, P._f0x, P._f0y, out, tmp)
    for _ in range(4):
        mask = rng.random(tiles.nt) < 0.15
        mask[-1, -1] = True
        cells = np.kron(mask, np.ones((tiles.size, tiles.size), bool))[: grid.nx, : grid.ny]
        rho = np.where(cells, rng.random(grid.shape), rho)
        pf_kernels.anterpolate_tiles(rho, c, P._f0x, P._f0y, mask, tiles.size, tmp, out)
        want = np.zeros(P.nodes)
        pf_kernels.anterpolate_cubic(rho, c, P._f0x, P._f0y, want)
        np.testing.assert_array_equal(out, want)


def test_potential_field_of_an_incremental_step_is_that_of_a_fresh_engine():
    """A CoverageControl-like world: the FFT path's commands after a few incremental steps
    (spreading kept between steps) equal a fresh engine's, bit for bit."""
    case = bench.coverage_case("cc", "switching", 6, cells=256)
    fp = case.footprint
    inc = Engine(case.grid, [case.task], pf_method="fft", reuse_buffers=True, threads=1)
    inc.bind([Slot(a, 0, fp) for a in range(case.n)])
    rng = np.random.default_rng(1)
    pos = case.positions.copy()
    agents = np.arange(case.n)
    inc.evaluate(pos, np.zeros(case.n)).potential(agents, 1.0, 1e-6)
    for _ in range(4):
        pos[rng.integers(case.n)] += rng.normal(0.0, 1.5, 2)
        fs = inc.evaluate(pos, np.zeros(case.n))
        assert inc.last_dirty < 0.5
        got = fs.potential(agents, 1.0, 1e-6)
        fresh = Engine(case.grid, [case.task], pf_method="fft", threads=1)
        fresh.bind([Slot(a, 0, fp) for a in range(case.n)])
        want = fresh.evaluate(pos, np.zeros(case.n)).potential(agents, 1.0, 1e-6)
        np.testing.assert_array_equal(got, want)


def test_read_only_poses_from_a_simulator_state_take_the_incremental_path():
    """SimState's arrays are read-only: the engine must accept them as they are (a compiled
    kernel once refused a mix of read-only and writable poses), and stay bit-identical."""
    case = bench.coverage_case("cc", "switching", 4, cells=128)
    sim = dfs.Simulator(case.scenario(), threads=1)
    s0 = sim.reset()
    s1, _ = sim.step(s0)
    assert not s1.positions.flags.writeable
    eng = sim.engine
    for st in (s0, s1, s0):
        fs = eng.evaluate(st.positions, st.headings, 0.0)
        assert eng.last_dirty < 1.0
        ref = Engine(case.grid, [case.task], threads=1)
        ref.bind(eng.slots)
        _assert_same(fs, ref.evaluate(st.positions, st.headings, 0.0))


def test_incremental_steps_on_every_thread_give_the_bits_of_one_thread(monkeypatch):
    """The masked splat in bands of rows (several threads) and window by window (one) and the
    tile pass in parallel: the same bits, step after step."""
    from dfswarm.core import jit

    monkeypatch.setattr(jit, "PARALLEL_WORK", 0)  # every kernel call in parallel
    case = bench.coverage_case("cc", "switching", 8, cells=192)
    rng = np.random.default_rng(8)
    moves = [rng.normal(0.0, 2.0, (case.n, 2)) * (rng.random((case.n, 1)) < 0.3)
             for _ in range(4)]  # fmt: skip
    runs = []
    for threads in (1, jit.MAX_THREADS):
        eng = Engine(case.grid, [case.task], pf_method="fft", reuse_buffers=True,
                     threads=threads)  # fmt: skip
        eng.bind([Slot(a, 0, case.footprint) for a in range(case.n)])
        pos, out = case.positions.copy(), []
        for mv in [np.zeros_like(pos), *moves]:
            pos = pos + mv
            fs = eng.evaluate(pos, np.zeros(case.n))
            u = fs.potential(np.arange(case.n), 1.0, 1e-6)
            out.append((fs.current[0].copy(), fs.density(0).copy(), fs.cost, u, eng.last_dirty))
        runs.append(out)
    jit.use_threads(jit.MAX_THREADS)
    assert any(step[4] < 1.0 for step in runs[0])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[2] == b[2]
        np.testing.assert_array_equal(a[3], b[3])
