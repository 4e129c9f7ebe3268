"""The classical baselines: facts of Lloyd's algorithm, the Hungarian assignment and SMC."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core.ergodic import CosineBasis
from dfswarm.core.footprints import DiskFootprint, GaussianFootprint
from dfswarm.core.grid import Grid
from dfswarm.core.tasks import RasterRegion, Task
from dfswarm.core.voronoi import geometric_centroids, locational_cost, voronoi_cells
from dfswarm.mission.load import ScenarioError, scenario_from_dict
from dfswarm.sim.laws import AssignmentLaw, ErgodicLaw, LloydLaw, make_law
from dfswarm.sim.laws.baseline import demand
from dfswarm.sim.laws.goals import demand_goals
from dfswarm.sim.state import Mode


def _mission(law: str, positions, *, targets=None, duration=5.0, **gains) -> dfs.Scenario:
    doc = {
        "domain": {"bounds": [[-5.0, 5.0], [-5.0, 5.0]], "spacing": 0.1},
        "footprints": {"s": {"shape": "gaussian", "sigma": 0.5, "radius": 1.0}},
        "agents": [{"footprint": "s", "positions": [list(map(float, p)) for p in positions]}],
        "controller": {"law": law, **gains},
        "simulation": {"dt": 0.05, "duration": duration},
    }
    if targets is None:
        doc["regions"] = [
            {"shape": "disk", "center": [1.0, 0.5], "radius": 3.0},
            {"shape": "disk", "center": [-2.0, -2.0], "radius": 1.5, "level": 2.0},
        ]
    else:
        doc["targets"] = [{"footprint": "s", "positions": [list(map(float, t)) for t in targets]}]
    return scenario_from_dict(doc)


START = np.random.default_rng(3).uniform(-4.5, 4.5, size=(6, 2))


def _run(sc, steps, law=None):
    sim = dfs.Simulator(sc, law)
    state = sim.reset()
    states = [state]
    for _ in range(steps):
        state, _ = sim.step(state)
        states.append(state)
    return sim, states


def test_cells_against_brute_force():
    sc = _mission("lloyd", START)
    g = sc.grid
    X, Y = g.mesh()
    phi = np.exp(-(X**2 + Y**2) / 8)
    cells = voronoi_cells(g, START, phi)
    d2 = (X[..., None] - START[:, 0]) ** 2 + (Y[..., None] - START[:, 1]) ** 2
    lab = np.argmin(d2, axis=-1)
    for i in range(len(START)):
        w = np.where(lab == i, phi, 0.0) * g.cell_area
        assert cells.mass[i] == pytest.approx(w.sum(), rel=1e-12)
        assert cells.centroid[i, 0] == pytest.approx((w * X).sum() / w.sum(), rel=1e-10)
        assert cells.cost[i] == pytest.approx((w * d2[..., i]).sum(), rel=1e-10)


@pytest.mark.slow
def test_lloyd_cost_never_increases_and_agents_end_at_centroids():
    sc = _mission("lloyd", START, lloyd_gain=4.0)  # k·dt = 0.2: a fifth of the way a step
    sim, states = _run(sc, 300)
    phi = demand(sim.evaluate(states[0]).fields)
    H = np.array([locational_cost(sc.grid, s.positions, phi) for s in states])
    assert np.all(np.diff(H) <= 1e-9 * H[0]), np.diff(H).max()
    assert H[-1] < 0.5 * H[0]
    last = states[-1]
    cells = voronoi_cells(sc.grid, last.positions, phi)
    err = np.linalg.norm(cells.centroid - last.positions, axis=1)
    assert err.max() <= max(sc.grid.dx, sc.grid.dy), err
    assert set(sim.evaluate(last).mode.tolist()) == {int(Mode.BASELINE)}


def test_lloyd_agents_with_empty_cells_stay_or_head_for_their_cells_centroid():
    """Agents far from the demand hold empty cells: with lloyd_empty = "stay" they wait (until
    their cell gains demand as the others move); with "centroid" (CoverageControl's rule) they
    set off at once for their cells' geometric centroids. H never increases either way."""
    far = np.vstack([START[:3], [[-4.5, 4.5], [4.5, 4.5], [-4.5, -4.5]]])
    out = {}
    for rule in ("stay", "centroid"):
        sc = _mission("lloyd", far, lloyd_gain=4.0, lloyd_empty=rule, duration=15.0)
        sim, states = _run(sc, 300)
        phi = demand(sim.evaluate(states[0]).fields)
        empty = voronoi_cells(sc.grid, far, phi, positive=True).mass == 0
        assert empty.sum() >= 1
        H = np.array([locational_cost(sc.grid, s.positions, phi) for s in states])
        assert np.all(np.diff(H) <= 1e-9 * H[0]), np.diff(H).max()
        moved = np.linalg.norm(states[1].positions - far, axis=1) > 0
        out[rule] = (H[-1], empty, moved)
    (h_stay, empty, moved_stay), (h_cent, _, moved_cent) = out["stay"], out["centroid"]
    assert not moved_stay[empty].any() and moved_cent[empty].all()
    assert moved_stay[~empty].all()
    assert h_cent < 0.9 * h_stay  # 41.4 against 49.6: the empty agents found work
    with pytest.raises(ScenarioError, match=r"controller\.lloyd_empty"):
        _mission("lloyd", far, lloyd_empty="nearest")


def test_geometric_centroids_are_the_means_of_the_cells_centres():
    g = _mission("lloyd", START).grid
    rng = np.random.default_rng(4)
    p = rng.uniform(-6.0, 6.0, (40, 2))
    cells = voronoi_cells(g, p, np.ones(g.shape))
    X, Y = g.mesh()
    n = np.bincount(cells.label, minlength=40)
    with np.errstate(invalid="ignore"):
        want = np.column_stack([np.bincount(cells.label, X.ravel(), 40),
                                np.bincount(cells.label, Y.ravel(), 40)]) / n[:, None]  # fmt: skip
    got = geometric_centroids(g, cells.label, 40)
    np.testing.assert_array_equal(got[n > 0], want[n > 0])
    assert np.isnan(got[n == 0]).all()


def test_lloyd_on_the_unmet_demand_is_a_choice():
    law = make_law("lloyd", lloyd_density="error", lloyd_gain=2.0, alpha=3.0)
    assert isinstance(law, LloydLaw) and law.lloyd_density == "error"
    with pytest.raises(ValueError, match="lloyd_density"):
        LloydLaw(lloyd_density="elsewhere")


def _total(p, goals, match):
    return sum(np.linalg.norm(p[r] - goals[c]) for r, c in match.items())


@pytest.mark.slow
def test_assignment_is_optimal_and_redone_on_a_loss():
    rng = np.random.default_rng(7)
    goals = rng.uniform(-4.5, 4.5, size=(6, 2))
    sc = _mission("assignment", START, targets=goals, duration=8.0)
    sim, states = _run(sc, 1)
    match = states[1].law_states[0].goal_of
    assert sorted(match) == list(range(6)) and sorted(match.values()) == list(range(6))
    best = min(
        sum(np.linalg.norm(START[i] - goals[j]) for i, j in enumerate(perm))
        for perm in itertools.permutations(range(6))
    )
    assert _total(START, goals, match) == pytest.approx(best, rel=1e-12)

    # lose agent 2 mid-way: the five left are matched again, optimally, from where they are
    state = states[1]
    for _ in range(10):
        state, _ = sim.step(state)
    state = sim.lose_agents(state, [2])
    state, _ = sim.step(state)
    left = [0, 1, 3, 4, 5]
    new = state.law_states[0].goal_of
    assert sorted(new) == left
    p = sim.evaluate(state).fields.positions  # positions at the re-match
    best = min(
        sum(np.linalg.norm(p[a] - goals[j]) for a, j in zip(left, perm, strict=True))
        for perm in itertools.permutations(range(6), 5)
    )
    # the matching was made one step earlier; allow that step's motion
    assert _total(p, goals, {a: new[a] for a in left}) <= best + 5 * 0.05 * 2 * 10


def test_assignment_reaches_every_target():
    goals = np.random.default_rng(8).uniform(-4, 4, size=(6, 2))
    sc = _mission("assignment", START, targets=goals, duration=8.0)
    res = dfs.simulate(sc)
    assert res.cost[-1] < 1e-6 * res.cost[0]
    assert res.law == "assignment" or "assignment" in str(res.law)


def test_assignment_without_targets_spreads_over_the_demand():
    sc = _mission("assignment", START, duration=6.0)
    res = dfs.simulate(sc)
    assert res.cost[-1] < 0.9 * res.cost[0]
    with pytest.raises(ValueError, match="assign_gain"):
        AssignmentLaw(assign_gain=0.0)


def _shaped(fps, weight=1.5, n=4, seed=0):
    """A raster demand (smooth bumps on noise, some cells without demand), two groups with
    different DFs."""
    rng = np.random.default_rng(seed)
    grid = Grid(((0.0, 6.0), (0.0, 5.0)), 0.25)
    X, Y = grid.mesh()
    img = 0.3 * rng.random(grid.shape) * (rng.random(grid.shape) < 0.8)
    for cx, cy, h in rng.uniform((1, 1, 0.5), (5, 4, 1.5), (4, 3)):
        img += h * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / 1.5)
    task = Task("t", regions=[RasterRegion(img[:, ::-1].T)], weight=weight)
    groups = [dfs.AgentGroup(positions=rng.uniform(0, 5, (n, 2)), footprints=fp) for fp in fps]
    return dfs.Scenario(grid, groups, [task], law=AssignmentLaw(), dt=0.05, duration=3.0)


def _pursuit_reference(sc):
    """Agent after agent: the cell where Σ max(0, L)·D_q is largest (D_q: the agent's DF at
    cell centre q, on the whole grid), stop when it is 0; L −= w·D_q. Dense, every cell."""
    g = sc.grid
    X, Y = g.mesh()
    w = sc.tasks[0].weight
    left = sc.fields(sc.initial_positions).desired[0] * w
    goals = []
    for grp in sc.agents:
        fp = grp.footprints.resolve(min(g.dx, g.dy))
        for _ in range(len(grp)):
            pos = np.maximum(left, 0.0)
            corr = np.array([np.sum(pos * fp.on_grid(g, (x, y)))
                             for x, y in zip(X.ravel(), Y.ravel(), strict=True)])  # fmt: skip
            i = int(np.argmax(corr))
            if not corr[i] > 0:
                return np.array(goals).reshape(-1, 2)
            q = (X.ravel()[i], Y.ravel()[i])
            goals.append(q)
            left = left - w * fp.on_grid(g, q)
    return np.array(goals).reshape(-1, 2)


def test_goals_without_targets_are_the_matching_pursuit_of_the_demand():
    """The FFT correlations, updated only where a pick changed them, pick the same cells as the
    dense pursuit; two DFs (a Gaussian and a disk) in one swarm, a task weight of 1.5."""
    sc = _shaped([GaussianFootprint(1.0, 0.5, 1.0), DiskFootprint(0.8, 0.6)])
    sim = dfs.Simulator(sc)
    fields = sim.evaluate(sim.reset()).fields
    got = demand_goals(fields, np.arange(8))
    want = _pursuit_reference(sc)
    assert len(want) == 8
    np.testing.assert_array_equal(got, want)
    assert len({tuple(q) for q in got}) == 8


def test_goals_stop_where_no_demand_is_left_and_the_others_stay():
    """A small spot that one footprint covers: one goal, so one agent flies and five stay."""
    doc = {
        "domain": {"bounds": [[-5.0, 5.0], [-5.0, 5.0]], "spacing": 0.1},
        "footprints": {"s": {"shape": "gaussian", "sigma": 0.5, "radius": 1.0}},
        "agents": [{"footprint": "s", "positions": [list(map(float, p)) for p in START]}],
        "regions": [{"shape": "disk", "center": [1.0, 0.5], "radius": 0.3, "level": 0.2}],
        "controller": {"law": "assignment"},
        "simulation": {"dt": 0.05, "duration": 4.0},
    }
    sc = scenario_from_dict(doc)
    sim = dfs.Simulator(sc)
    goals = demand_goals(sim.evaluate(sim.reset()).fields, np.arange(6))
    assert len(goals) == 1 and np.hypot(*(goals[0] - (1.0, 0.5))) < 0.1
    res = dfs.simulate(sc)
    moved = np.linalg.norm(res.positions[-1] - res.positions[0], axis=1) > 0
    assert moved.sum() == 1
    assert np.linalg.norm(res.positions[-1][moved] - goals[0]) < 1e-3
    assert res.cost[-1] == 0.0  # the footprint covers the spot: nothing left to do


@pytest.mark.slow
def test_ergodic_metric_decreases():
    sc = _mission("ergodic", START, duration=30.0, ergodic_coefficients=8)
    sim, states = _run(sc, 600)
    metric = np.array([s.law_states[0].metric for s in states[2:]])
    assert np.all(np.isfinite(metric))
    # agents that stay put keep the metric of their starting points, whatever t
    basis = CosineBasis(sc.grid, 8)
    mu = basis.coefficients(demand(sim.evaluate(states[0]).fields))
    still = basis.metric(basis.at(START)[0].mean(axis=0), mu)
    assert metric[0] == pytest.approx(still, rel=1e-9)
    # SMC's time-averaged visits spread over the demand: the metric falls by far
    late = metric[len(metric) // 2 :]
    assert late.max() < 0.1 * still
    assert late.max() < metric[: len(metric) // 10].max()


def test_ergodic_keys_are_checked_by_the_file():
    with pytest.raises(ScenarioError, match=r"controller\.ergodic_coefficients"):
        _mission("ergodic", START, ergodic_coefficients=0)
    with pytest.raises(ScenarioError, match=r"controller\.law"):
        _mission("voronoi", START)
    assert ErgodicLaw(ergodic_coefficients=3).gains()["ergodic_coefficients"] == 3


def test_assignment_is_redone_when_a_target_appears():
    doc = {
        "domain": {"bounds": [[-5.0, 5.0], [-5.0, 5.0]], "spacing": 0.2},
        "footprints": {"s": {"shape": "gaussian", "sigma": 0.5, "radius": 1.0}},
        "agents": [{"footprint": "s", "positions": [[-4.0, 0.0], [0.0, -4.0], [4.0, 0.0]]}],
        "targets": [
            {"footprint": "s", "positions": [[-3.0, 1.0], [3.0, 1.0]]},
            {"footprint": "s", "positions": [[0.0, -3.0]], "appear": 1.0},
        ],
        "controller": {"law": "assignment"},
        "simulation": {"dt": 0.05, "duration": 6.0},
    }
    sim, states = _run(scenario_from_dict(doc), 120)
    before = states[10].law_states[0].goal_of  # t = 0.45: two targets, one agent left over
    after = states[-1].law_states[0].goal_of
    assert len(before) == 2 and 1 not in before  # agent 1 is the farthest from both
    assert len(after) == 3 and after[1] == 2  # the new target is agent 1's
    assert sim.evaluate(states[-1]).cost < 1e-6
