"""Shortcuts that make a step or a one-off command cheaper without changing a bit.

Each one is checked against the path it replaces: the agents' order computed in plain Python
for a few agents against NumPy's; the near part of the potential field that skips rows of
tiles without error against the one that sums every row (and a wrong count, which must
change the answer, shows the skip is taken); the clip without np.clip; and
``Scenario.control``/``cost``, which now keep their slots, laws and arrays from call to call,
against a fresh scenario, with the FieldState that ``Scenario.fields`` returned untouched.
"""

from __future__ import annotations

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core import kernels, pf_kernels
from dfswarm.core.fieldpass import tiles_of
from dfswarm.core.potential_fft import PotentialFFT


def _order_numpy(pos, x0, y0, dx, dy, tile, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(kernels, "_FEW", 0)
        return kernels._order(pos, x0, y0, dx, dy, tile)


def test_the_order_of_a_few_agents_is_numpys(monkeypatch):
    """Cell edges, duplicates, agents outside the grid and infinite coordinates included."""
    rng = np.random.default_rng(4)
    for trial in range(3000):
        n = int(rng.integers(2, kernels._FEW + 1))
        pos = rng.uniform(-12.0, 12.0, (n, 2))
        if trial % 3 == 0:
            pos = np.round(pos / 0.05) * 0.05  # on cell edges
        if trial % 5 == 0:
            pos[-1] = pos[0]
        if trial % 7 == 0:
            pos[0, int(rng.integers(0, 2))] = np.inf if trial % 2 else -np.inf
        tile = int(rng.integers(1, 90))
        few = kernels._order(pos, -10.0, -10.0, 0.05, 0.05, tile)
        np.testing.assert_array_equal(few, _order_numpy(pos, -10.0, -10.0, 0.05, 0.05, tile,
                                                        monkeypatch))  # fmt: skip
        assert few.dtype == np.int64


def test_a_few_agents_with_a_nan_coordinate_are_ordered_as_numpy_orders_them(monkeypatch):
    pos = np.array([[1.0, 2.0], [np.nan, 0.0], [-3.0, 4.0]])
    with np.errstate(invalid="ignore"):  # NumPy's cast of NaN to an integer
        np.testing.assert_array_equal(
            kernels._order(pos, -10.0, -10.0, 0.05, 0.05, 83),
            _order_numpy(pos, -10.0, -10.0, 0.05, 0.05, 83, monkeypatch),
        )


def _rho_with_empty_tiles(g: dfs.Grid, seed: int) -> np.ndarray:
    """A density that is 0 over most tiles, with patches of error and single cells."""
    rng = np.random.default_rng(seed)
    rho = np.zeros(g.shape)
    for _ in range(3):
        i, j = rng.integers(0, g.nx - 20), rng.integers(0, g.ny - 20)
        rho[i : i + 20, j : j + 13] = rng.uniform(0.0, 1e-3, (20, 13))
    rho.flat[rng.integers(0, rho.size, 5)] = 2e-3
    return rho


def _counts(rho: np.ndarray, ts: int) -> np.ndarray:
    t = tiles_of(rho.shape, ts)
    pad = np.zeros((t.nt[0] * ts, t.nt[1] * ts))
    pad[: rho.shape[0], : rho.shape[1]] = rho
    return (pad.reshape(t.nt[0], ts, t.nt[1], ts) > 0).sum(axis=(1, 3)).astype(np.int64)


@pytest.mark.parametrize("coarsen", [1, 2, 4])
def test_near_sums_that_skip_tiles_without_error_are_the_same_bits(coarsen):
    g = dfs.Grid(((-10.0, 10.0), (-7.0, 9.0)), 0.05)
    P = PotentialFFT(g, 1.0, 1e-6, coarsen=coarsen)
    rng = np.random.default_rng(coarsen)
    for seed in range(3):
        rho = _rho_with_empty_tiles(g, seed)
        pos = np.column_stack([rng.uniform(-10, 10, 300), rng.uniform(-7, 9, 300)])
        pos[:5] = [[-10.0, -7.0], [10.0, 9.0], [0.0, 0.0], [0.0, 0.0], [-10.0, 9.0]]
        args = (*g.origin, g.dx, g.dy, rho, 1.0, 1e-6, P.r1, P.r2)
        every, skip = np.zeros((len(pos), 2)), np.zeros((len(pos), 2))
        pf_kernels.pf_near(pos, *args, every)
        pf_kernels.pf_near(pos, *args, skip, (_counts(rho, 16), 16))
        np.testing.assert_array_equal(skip, every)
        assert np.count_nonzero(every) > 0
        # through the evaluation too
        np.testing.assert_array_equal(P(rho, pos, None, (_counts(rho, 16), 16)), P(rho, pos))


def test_a_wrong_tile_count_changes_the_near_sum_so_the_skip_is_taken():
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.05)
    P = PotentialFFT(g, 1.0, 1e-6, coarsen=2)
    rho = _rho_with_empty_tiles(g, 0)
    i, j = np.argwhere(rho > 0)[0]
    pos = g.origin + (np.array([[i, j]]) + 0.5) * g.dx + 0.3  # next to error
    args = (*g.origin, g.dx, g.dy, rho, 1.0, 1e-6, P.r1, P.r2)
    right, wrong = np.zeros((1, 2)), np.zeros((1, 2))
    pf_kernels.pf_near(pos, *args, right, (_counts(rho, 16), 16))
    pf_kernels.pf_near(pos, *args, wrong, (np.zeros_like(_counts(rho, 16)), 16))
    assert np.count_nonzero(right) == 2
    np.testing.assert_array_equal(wrong, 0.0)  # told there is no error: every row skipped


def test_the_clip_is_np_clip():
    g = dfs.Grid(((-10.0, 10.0), (-3.0, 5.0)), 0.05)
    rng = np.random.default_rng(0)
    p = rng.uniform(-20.0, 20.0, (500, 2))
    p[0] = (np.nan, 1.0)
    p[1] = (np.inf, -np.inf)
    p[2] = (-0.0, 5.0)
    want = p.copy()
    want[:, 0] = np.clip(want[:, 0], -10.0, 10.0)
    want[:, 1] = np.clip(want[:, 1], -3.0, 5.0)
    got = g.clip(p)
    np.testing.assert_array_equal(got, want)
    assert np.signbit(got[2, 0])
    assert got is not p and np.isnan(p[0, 0])  # a copy: the input is left as it was
    np.testing.assert_array_equal(g.clip([11.0, -4.0]), [10.0, -3.0])


def _mission(n: int, seed: int) -> dfs.Scenario:
    rng = np.random.default_rng(seed)
    fp = dfs.GaussianFootprint(1.0, 0.5, 1.0)
    targets = [dfs.Target(fp, tuple(p)) for p in rng.uniform(-8, 0, (6, 2))]
    groups = [
        dfs.AgentGroup(rng.uniform(-9, 9, (n, 2)), fp),
        dfs.AgentGroup(rng.uniform(-9, 9, (n // 2, 2)), fp, law=dfs.GradientLaw()),
    ]
    grid = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.1)
    law = dfs.SwitchingLaw(neighborhood=1.0)
    return dfs.Scenario(grid, groups, [dfs.Task("t", targets)], law=law)


def test_repeated_commands_are_those_of_a_fresh_scenario():
    """Calls with other positions, other numbers of agents and other laws in between."""
    sc = _mission(40, 1)
    rng = np.random.default_rng(2)
    calls = [(rng.uniform(-9, 9, (n, 2)), law) for n, law in
             [(60, None), (60, "potential"), (25, None), (60, "switching"), (60, None),
              (60, "potential"), (1, "gradient")]]  # fmt: skip
    for pos, law in calls:
        u = sc.control(pos, law)
        np.testing.assert_array_equal(u, _mission(40, 1).control(pos, law))
        assert sc.cost(pos) == _mission(40, 1).cost(pos)
    with pytest.raises(ValueError, match="got 61 positions for 60 agents"):
        sc.control(rng.uniform(-9, 9, (61, 2)))


def test_fields_returned_earlier_are_not_overwritten_by_later_commands():
    sc = _mission(40, 3)
    rng = np.random.default_rng(4)
    p1, p2 = rng.uniform(-9, 9, (60, 2)), rng.uniform(-9, 9, (60, 2))
    fs = sc.fields(p1)
    kept = [a.copy() for a in (*fs.current, *fs.error)]
    sc.control(p2)
    sc.cost(p2)
    for a, b in zip((*fs.current, *fs.error), kept, strict=True):
        np.testing.assert_array_equal(a, b)
    assert fs.cost == sc.cost(p1)


def test_a_raster_regions_values_are_kept_per_grid_and_its_image_is_its_own():
    img = np.arange(12.0).reshape(3, 4)
    region = dfs.RasterRegion(img, 2.0)
    g1 = dfs.Grid(((0.0, 4.0), (0.0, 3.0)), 0.5)
    g2 = dfs.Grid(((0.0, 4.0), (0.0, 3.0)), 0.25)
    v1 = region.values(g1)
    assert region.values(dfs.Grid(((0.0, 4.0), (0.0, 3.0)), 0.5)) is v1  # an equal grid
    v2 = region.values(g2)
    assert v2.shape == (16, 12) and v1.shape == (8, 6)
    np.testing.assert_array_equal(region.values(g1), v1)
    assert not v1.flags.writeable and not region.image.flags.writeable
    fresh = dfs.RasterRegion(img.copy(), 2.0).values(g1)
    img[:] = 0.0  # the caller's array: the region keeps its own copy
    np.testing.assert_array_equal(region.values(g1), fresh)
    np.testing.assert_array_equal(region.image, np.arange(12.0).reshape(3, 4))
    assert region.values(g1).max() > 0


def test_a_state_replaced_is_what_dataclasses_replace_gives():
    import dataclasses

    sc = dfs.load_scenario("fig4a")
    sim = dfs.Simulator(sc)
    st = sim.reset()
    assert st.active.all()
    lost = np.array(st.status)
    lost[2] = dfs.Status.LOST
    for changes in ({"step": 3, "time": 0.15}, {"status": lost}, {"positions": st.positions + 1}):
        new, ref = st.replace(**changes), dataclasses.replace(st, **changes)
        for f in dataclasses.fields(ref):
            a, b = getattr(new, f.name), getattr(ref, f.name)
            assert np.array_equal(a, b) if isinstance(b, np.ndarray) else a == b, f.name
        np.testing.assert_array_equal(new.active, ref.active)
        assert not new.positions.flags.writeable
    assert not st.replace(status=lost).active[2]
    with pytest.raises(TypeError, match="nonsense"):
        st.replace(nonsense=1)


def test_a_run_hands_over_its_last_fields_and_a_given_simulator_keeps_its_own():
    sc = dfs.load_scenario("fig4a")
    own = dfs.simulate(sc, duration=0.5)
    sim = dfs.Simulator(sc, duration=0.5)
    given = dfs.simulate(sc, simulator=sim)
    for a, b in zip(own.final_error + own.final_desired, given.final_error + given.final_desired,
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    state = sim.reset()
    sim.step(state)  # the given simulator runs on: the result's arrays are copies
    np.testing.assert_array_equal(given.final_error[0], own.final_error[0])


def test_members_follow_a_status_change():
    sc = dfs.load_scenario("fig4a")
    sim = dfs.Simulator(sc)
    st = sim.reset()
    np.testing.assert_array_equal(sim.members(st)[0], np.arange(5))
    lost = np.array(st.status)
    lost[1] = dfs.Status.LOST
    np.testing.assert_array_equal(sim.members(st.replace(status=lost))[0], [0, 2, 3, 4])
    np.testing.assert_array_equal(sim.members(st)[0], np.arange(5))


def test_whether_tiles_can_follow_is_asked_again_after_a_new_binding_or_new_tasks():
    """Found once per binding: a binding of disks, then tasks with a moving target, after
    incremental steps, are each evaluated in full (and right), not on the old answer."""
    from dfswarm.core.engine import Engine, Slot

    rng = np.random.default_rng(8)
    grid = dfs.Grid(((0.0, 12.8), (0.0, 12.8)), 0.1)
    gauss, disk = dfs.GaussianFootprint(1.0, 0.5, 1.0), dfs.DiskFootprint(1.0, 1.0)
    tasks = [dfs.Task("t", [dfs.Target(gauss, (6.0, 6.0))])]
    pos = rng.uniform(1, 11, (6, 2))
    moved = pos.copy()
    moved[0] += 0.05
    eng = Engine(grid, tasks, reuse_buffers=True, threads=1)
    eng.bind([Slot(a, 0, gauss) for a in range(6)])
    eng.evaluate(pos, np.zeros(6))
    eng.evaluate(moved, np.zeros(6))
    assert eng.last_dirty < 0.5  # incremental
    for slots, new_tasks in (
        ([Slot(a, 0, disk) for a in range(6)], None),
        ([Slot(a, 0, gauss) for a in range(6)],
         [dfs.Task("t", [dfs.Target(gauss, (6.0, 6.0), velocity=(0.1, 0.0))])]),
    ):  # fmt: skip
        eng.bind(slots)
        if new_tasks is not None:
            eng.set_tasks(new_tasks)
        eng.evaluate(pos, np.zeros(6))
        fs = eng.evaluate(moved, np.zeros(6))
        assert eng.last_dirty == 1.0
        ref = Engine(grid, new_tasks or tasks, threads=1)
        ref.bind(slots)
        want = ref.evaluate(moved, np.zeros(6))
        np.testing.assert_array_equal(fs.error[0], want.error[0])
        assert fs.cost == want.cost


def test_an_agent_with_two_dfs_for_one_task_gets_both_weights_of_the_potential_field():
    """Rows that repeat (two DFs of one agent for the same task) still add up, as np.add.at
    adds them. The agents are away from the demand, so their DFs leave ρ as it is and
    u = (ω1 + ω2)·pull."""
    from dfswarm.core.engine import Engine, Slot

    grid = dfs.Grid(((0.0, 12.8), (0.0, 12.8)), 0.1)
    g1, g2 = dfs.GaussianFootprint(1.0, 0.5, 1.0), dfs.GaussianFootprint(0.5, 0.4, 0.8)
    tasks = [dfs.Task("t", [dfs.Target(g1, (3.0, 3.0)), dfs.Target(g1, (9.0, 8.0))])]
    pos = np.array([[6.0, 6.0], [10.0, 2.0]])
    two = Engine(grid, tasks, threads=1)
    two.bind([Slot(0, 0, g1, 0.3), Slot(0, 0, g2, 0.5), Slot(1, 0, g1, 1.0)])
    one = Engine(grid, tasks, threads=1)
    one.bind([Slot(0, 0, g1, 1.0), Slot(1, 0, g1, 1.0)])
    u2 = two.evaluate(pos, np.zeros(2)).potential(np.arange(2), 1.0, 1e-6)
    fs1 = one.evaluate(pos, np.zeros(2))
    pull = fs1.potential(np.arange(2), 1.0, 1e-6)
    assert np.abs(pull).min() > 0
    np.testing.assert_allclose(u2, [0.8 * pull[0], pull[1]], rtol=1e-12)
    np.testing.assert_array_equal(fs1.potential(np.array([1]), 1.0, 1e-6)[0], pull[1])
