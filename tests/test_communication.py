"""Decentralised execution (issue 8): each agent acts on what reaches it over a graph."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.information import KEY

Communication = dfs.Communication  # the public name

BOX = ((-5.0, 5.0), (-5.0, 5.0))
FP = dfs.GaussianFootprint(1.0, 0.8, 1.6)
START = [[-3.0, -3.0], [-2.2, -3.0], [-3.0, -2.1], [3.0, 3.0], [2.0, 3.2], [0.0, 0.5], [0.6, 0.5]]
TARGETS = [(-2.5, 2.5), (2.5, -2.5), (0.0, 0.0), (2.6, 2.6)]


def scenario(law="switching", positions=START, comm=None, duration=1.0):
    task = dfs.Task("t", [dfs.Target(FP, p) for p in TARGETS])
    group = dfs.AgentGroup(np.array(positions, float), FP)
    return dfs.Scenario(dfs.Grid(BOX, 0.1), [group], [task], law=dfs.make_law(law), dt=0.05,
                        duration=duration, communication=comm)  # fmt: skip


def run(sc, steps, **kw):
    sim = dfs.Simulator(sc, pf_method="direct", **kw)
    s = sim.reset()
    out = [s.positions]
    for _ in range(steps):
        s, _ = sim.step(s)
        out.append(s.positions)
    return sim, s, np.array(out)


def by_hand(sim, state, i, known, law):
    """Agent i's command from a dense Ê_i = D* − D_i − Σ_{j ∈ known} D_j, every cell."""
    g = sim.grid
    X, Y = g.mesh()
    p = state.positions
    est = sim.engine.desired(0, state.time).copy()
    for j in [i, *known]:
        est -= FP.evaluate(X - p[j, 0], Y - p[j, 1])[0]
    pos = np.maximum(est, 0.0) * g.cell_area
    if law == "gradient":
        _, dx, dy, _ = FP.evaluate(X - p[i, 0], Y - p[i, 1])
        return sim.laws[0].alpha * 2.0 * np.array([(dx * pos).sum(), (dy * pos).sum()])
    pl = sim.laws[0]
    ox, oy = X - p[i, 0], Y - p[i, 1]
    d2 = ox * ox + oy * oy
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(d2 > 0, pl.gamma_pf / (np.sqrt(d2) * (pl.gamma_d + pl.gamma_pf**2 * d2)), 0)
    return pl.beta * np.array([(k * ox * pos).sum(), (k * oy * pos).sum()])


# ------------------------------------------------------------ exact cases
@pytest.mark.slow
@pytest.mark.parametrize("law", ["switching", "potential"])
def test_gossip_with_full_range_no_loss_no_delay_is_global(law):
    diag = math.hypot(10.0, 10.0)
    _, _, ref = run(scenario(law), 20)
    _, _, got = run(scenario(law, comm=Communication("gossip", range=diag + 1)), 20)
    assert np.abs(got - ref).max() <= 1e-12


@pytest.mark.parametrize("law", ["gradient", "potential"])
def test_neighbors_with_range_zero_act_on_dstar_minus_own_df(law):
    sim, s, _ = run(scenario(law, comm=Communication("neighbors", range=0.0)), 0)
    u = sim.evaluate(s).command
    for i in range(len(START)):
        np.testing.assert_allclose(u[i], by_hand(sim, s, i, [], law), rtol=1e-9, atol=1e-12)
    # and it is not the global command (the others' DFs overlap the targets)
    g, gs, _ = run(scenario(law), 0)
    assert np.abs(g.evaluate(gs).command - u).max() > 1e-3


def test_gossip_with_total_loss_forgets_everyone_after_max_age():
    comm = Communication("gossip", range=100.0, max_age=0.5)
    sc = scenario("gradient", comm=comm)
    _, s, _ = run(sc, 4)  # everyone knows everyone (stale by at most a step)
    lossy_sc = dataclasses.replace(sc, communication=dataclasses.replace(comm, loss=1.0))
    lossy = dfs.Simulator(lossy_sc, pf_method="direct")
    t_heard = s.time
    while s.time - t_heard <= 0.5 + 1e-9:  # an entry older than max_age is forgotten
        assert np.isfinite(s.extra[KEY].stamp).sum() > len(START)  # still remembered
        s, _ = lossy.step(s)
    tab = s.extra[KEY]
    assert tab.delivered == 0 and tab.dropped > 0
    assert not np.isfinite(tab.stamp).any()
    u = lossy.evaluate(s).command
    for i in range(len(START)):
        np.testing.assert_allclose(u[i], by_hand(lossy, s, i, [], "gradient"), rtol=1e-9,
                                   atol=1e-12)  # fmt: skip


@pytest.mark.slow
def test_seeded_runs_are_reproducible_and_the_seed_matters():
    def go(seed):
        c = Communication("gossip", range=3.0, loss=0.3, delay=1, seed=seed)
        return run(scenario(comm=c), 15)[2]

    a, b, c = go(7), go(7), go(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_neighbors_command_ignores_agents_beyond_range_and_not_those_within():
    comm = Communication("neighbors", range=1.5)

    def cmd(moved):
        # the potential-field law reads the estimate over the whole domain
        sim, s, _ = run(scenario("potential", positions=moved, comm=comm), 0)
        return sim.evaluate(s).command

    base = cmd(START)
    far = [list(p) for p in START]
    far[3] = [2.8, 2.5]  # agent 3 moves onto a target; it is > 1.5 from agent 5 throughout
    assert np.array_equal(cmd(far)[5], base[5])
    near = [list(p) for p in START]
    near[6] = [0.4, 0.2]  # agent 6 is within range of agent 5 and moves
    assert np.abs(cmd(near)[5] - base[5]).max() > 1e-6
    # the same move of a far agent does change the global command
    g0 = run(scenario("potential", positions=START), 0)
    g1 = run(scenario("potential", positions=far), 0)
    assert np.abs(g0[0].evaluate(g0[1]).command[5] - g1[0].evaluate(g1[1]).command[5]).max() > 1e-6


def test_a_dropped_message_is_not_used():
    comm = Communication("neighbors", range=1.5, loss=0.5, seed=3)
    sim, s, _ = run(scenario("potential", comm=comm), 0)
    tab = s.extra[KEY]
    u = sim.evaluate(s).command
    p = s.positions
    checked = 0
    for i in range(len(START)):
        in_range = [j for j in range(len(START)) if j != i and np.hypot(*(p[j] - p[i])) <= 1.5]
        heard = [j for j in in_range if np.isfinite(tab.stamp[i, j])]
        np.testing.assert_allclose(u[i], by_hand(sim, s, i, heard, "potential"), rtol=1e-9,
                                   atol=1e-12)  # fmt: skip
        if len(heard) < len(in_range):  # a dropped link: acting on all would differ
            checked += np.abs(u[i] - by_hand(sim, s, i, in_range, "potential")).max() > 1e-6
    assert tab.dropped > 0 and checked > 0


def test_delay_makes_knowledge_older():
    _, s, _ = run(scenario(comm=Communication("neighbors", range=100.0, delay=2)), 5)
    st = s.extra[KEY].stamp
    off = ~np.eye(len(START), dtype=bool)
    np.testing.assert_allclose(st[off], s.time - 2 * 0.05, atol=1e-12)


# ------------------------------------------------------------ what it costs, measured
def test_probes_record_estimate_error_messages_and_components():
    res = dfs.simulate(scenario(comm=Communication("neighbors", range=0.0), duration=0.2),
                       pf_method="direct")  # fmt: skip
    err = res.extra["estimate_error"]
    assert err.shape == (len(res.time), len(START)) and (err[0] > 0).all()
    assert (res.extra["neighbors"] == 0).all() and (res.extra["components"] == len(START)).all()
    full = dfs.simulate(scenario(comm=Communication("gossip"), duration=0.2), pf_method="direct")
    assert np.abs(full.extra["estimate_error"]).max() == 0.0
    n = len(START)
    assert (full.extra["messages"] == n).all() and (full.extra["components"] == 1).all()
    # gossip: each broadcast carries the sender's table (n entries once everyone is known)
    assert full.extra["bytes"][-1] == n * n * 36


def test_estimate_error_matches_a_dense_computation():
    comm = Communication("neighbors", range=1.5)
    sim, s, _ = run(scenario(comm=comm), 0)
    ev = sim.evaluate(s)
    err = ev.informed.estimate_error()
    E = np.maximum(ev.fields.error[0], 0.0)
    X, Y = sim.grid.mesh()
    p = s.positions
    for i in range(len(START)):
        est = sim.engine.desired(0, 0.0).copy()
        for j in range(len(START)):
            if j == i or np.hypot(*(p[j] - p[i])) <= 1.5:
                est -= FP.evaluate(X - p[j, 0], Y - p[j, 1])[0]
        want = np.abs(np.maximum(est, 0) - E).sum() / E.sum()
        assert err[i] == pytest.approx(want, rel=1e-9, abs=1e-12)


# ------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"range": -1.0}, "communication.range"),
        ({"loss": 1.5}, "communication.loss"),
        ({"delay": 1.5}, "communication.delay"),
        ({"knowledge": "gosip"}, "communication.knowledge"),
        ({"accuracy": -0.01}, "communication.accuracy"),
        ({"accuracy": 0.6}, "communication.accuracy"),
        ({"accuracy": math.nan}, "communication.accuracy"),
    ],
)
def test_bad_settings_are_refused_in_python(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Communication(**{"knowledge": "gossip", **kw})


MISSION = """\
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.25

[footprints.sensor]
shape = "gaussian"
sigma = 0.5
radius = 1.0

[[targets]]
footprint = "sensor"
positions = [[1.0, 1.0], [-1.0, 1.0]]

[[agents]]
footprint = "sensor"
positions = [[0.0, -1.0], [0.5, -1.5], [-2.0, -2.0]]

[simulation]
duration = 0.3

[communication]
{comm}
"""


def _write(tmp_path, comm):
    f = tmp_path / "m.toml"
    f.write_text(MISSION.format(comm=comm))
    return f


@pytest.mark.parametrize(
    "line, key",
    [
        ("range = -1.0", "communication.range"),
        ("loss = 1.5", "communication.loss"),
        ("loss = -0.1", "communication.loss"),
        ("delay = 1.5", "communication.delay"),
        ('knowledge = "gosip"', "communication.knowledge"),
        ("latency = 1", "communication.latency"),
        ("accuracy = -0.01", "communication.accuracy"),
        ("accuracy = 0.75", "communication.accuracy"),
        ('accuracy = "high"', "communication.accuracy"),
    ],
)
def test_bad_communication_is_one_line_exit_2_nothing_written(tmp_path, line, key):
    from click.testing import CliRunner

    from dfswarm.apps.cli import main

    f = _write(tmp_path, line)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["run", str(f), "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and key in lines[0], res.output
    assert str(f) in lines[0] and not out.exists()


def test_run_writes_the_communication_section_and_trajectory_variables(tmp_path):
    import json

    from click.testing import CliRunner

    from dfswarm.apps.cli import main

    f = _write(tmp_path, 'knowledge = "neighbors"\nrange = 1.0\nloss = 0.2\nseed = 4')
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["run", str(f), "--out", str(out), "--no-figure"])
    assert res.exit_code == 0, res.output
    c = json.loads((out / "summary.json").read_text())["communication"]
    assert c["knowledge"] == "neighbors" and c["range"] == 1.0 and c["loss"] == 0.2
    steps = 6  # 0.3 s at dt = 0.05: rounds at t = 0 … 0.3
    assert c["messages_sent"] == 3 * (steps + 1)
    assert c["bytes_sent"] == 36 * c["messages_sent"]
    ds = dfs.load_trajectory(out / "trajectory.nc")
    assert ds["estimate_error"].shape == ds["neighbors"].shape == (steps + 1, 3)
    # agents 0 and 1 are 0.71 apart (each other's only neighbour); agent 2 is alone
    np.testing.assert_array_equal(ds["neighbors"].values[0], [1, 1, 0])
    err = ds["estimate_error"].values
    assert (err >= 0).all() and err.max() > 0  # once a DF that i does not know meets D* > 0
    # global knowledge (the default) writes no communication section
    g = tmp_path / "g.toml"
    g.write_text(MISSION.format(comm="").replace("[communication]\n", ""))
    res = CliRunner().invoke(main, ["run", str(g), "--out", str(tmp_path / "g"), "--no-figure"])
    assert res.exit_code == 0 and "communication" not in json.loads(
        (tmp_path / "g" / "summary.json").read_text()
    )


def test_comm_sweep_runs_and_refuses_a_negative_range(tmp_path):
    from click.testing import CliRunner

    from dfswarm.apps.cli import main
    from dfswarm.apps.comm_sweep import sweep

    f = _write(tmp_path, 'knowledge = "gossip"')
    res = sweep(dfs.load_scenario(f), ranges=(0.0, math.inf), losses=(0.0,))
    ratio = {(r["knowledge"], r["range"]): r["ratio"] for r in res["rows"]}
    assert ratio[("gossip", math.inf)] == pytest.approx(1.0, abs=1e-12)  # exactly global
    assert ratio[("neighbors", math.inf)] == pytest.approx(1.0, abs=1e-12)
    assert ratio[("neighbors", 0.0)] != pytest.approx(1.0, abs=1e-6)
    bad = CliRunner().invoke(main, ["comm-sweep", str(f), "--ranges", "1,-2",
                                    "--out", str(tmp_path / "p.png")])  # fmt: skip
    assert bad.exit_code == 2 and not (tmp_path / "p.png").exists()


def test_agents_added_and_lost_while_running_join_and_leave_the_tables():
    sim = dfs.Simulator(scenario(comm=Communication("gossip", range=100.0)), pf_method="direct")
    s = sim.reset()
    s, _ = sim.step(s)
    s = sim.add_agents(s, [[0.0, -2.0], [1.0, -2.0]], footprint=FP)
    s, _ = sim.step(s)
    n = len(START) + 2
    tab = s.extra[KEY]
    assert tab.n == n and np.isfinite(tab.stamp[:, -2:][: n - 2]).all()  # everyone heard them
    s = sim.lose_agents(s, [0])
    s, _ = sim.step(s)
    assert not np.isfinite(s.extra[KEY].stamp[0]).any()  # a lost agent keeps no table
    err = sim.evaluate(s).informed.estimate_error()
    assert np.isnan(err[0]) and np.all(err[1:] == 0.0)  # the others still know everyone exactly


def _merge_every_pair(ptr, snd, stamp, pos, head, t, own_pos, own_head, st, ps, hd):
    """The max-consensus merge as its definition: every (link, entry) pair in order."""
    for r in range(len(ptr) - 1):
        for j in snd[ptr[r] : ptr[r + 1]]:
            for m in range(stamp.shape[1]):
                s, p, h = (t, own_pos[j], own_head[j]) if m == j else (stamp[j, m], pos[j, m],
                                                                       head[j, m])  # fmt: skip
                if s > st[r, m]:
                    st[r, m], ps[r, m], hd[r, m] = s, p, h


@pytest.mark.slow
@pytest.mark.parametrize("t", [3.0, 2.0])  # 2.0: tables already hold entries stamped t
@pytest.mark.parametrize("n,links", [(40, 0.15), (90, 0.95)])  # few senders, many (two paths)
@pytest.mark.parametrize("variant", ["serial", "parallel"])
def test_gossip_merge_equals_comparing_every_pair(t, n, links, variant):
    from dfswarm.core.rounds import merge_freshest

    rng = np.random.default_rng(5)
    stamp = rng.choice([-np.inf, 0.0, 1.0, 2.0], size=(n, n))  # many ties
    pos, head = rng.normal(size=(n, n, 2)), rng.normal(size=(n, n))
    own_pos, own_head = rng.normal(size=(n, 2)), rng.normal(size=n)
    live = rng.random((n, n)) < links
    np.fill_diagonal(live, False)
    ptr = np.concatenate([[0], np.cumsum(live.sum(1))])
    _, snd = np.nonzero(live)
    snd = rng.permutation(snd)  # the sender order matters for ties: not sorted
    outs = []
    for merge in (getattr(merge_freshest, variant), _merge_every_pair):
        st = np.where(np.arange(n)[:, None] % 2 == 0, -np.inf, 1.0) * np.ones((1, n))
        ps, hd = np.zeros((n, n, 2)), np.zeros((n, n))
        merge(ptr, snd, stamp, pos, head, t, own_pos, own_head, st, ps, hd)
        outs.append((st, ps, hd))
    for a, b in zip(*outs, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("spread", [0.3, 4.0])  # overlapping splats (one box), far apart
def test_pf_correction_equals_a_dense_sum(spread):
    from dfswarm.core.estimate import ALL_CELLS, footprint_tables, pf_correction

    g = dfs.Grid(BOX, 0.1)
    X, Y = g.mesh()
    rng = np.random.default_rng(3)
    dstar = np.maximum(0.0, 1.0 - 0.05 * (X**2 + Y**2))  # zero near the corners
    base = dstar - 0.8 * FP.evaluate(X - 0.3, Y + 0.2)[0]  # changes sign
    true_e = base - 0.1
    sp = np.zeros((6, 5))
    sp[:, 1:3] = rng.uniform(-spread, spread, (6, 2))
    sp[:, 4] = rng.choice([-1.0, 1.0], 6)
    p = np.array([[0.05, -0.4], [3.0, 2.0]])
    ptr = np.array([0, 6, 6 + 0])  # agent 1: no splats
    gpf, gd = 0.7, 1e-3
    out = np.zeros((2, 3))
    pf_correction(p, ptr, sp, *footprint_tables([FP], 0.1), base, true_e, dstar, np.empty((0, 0)),
                  g.cell_area, g.origin[0], g.origin[1], g.dx, g.dy, gpf, gd, ALL_CELLS,
                  out)  # fmt: skip
    delta = sum(s * FP.evaluate(X - x, Y - y)[0] for _, x, y, _, s in sp)
    cells = (delta != 0) & (dstar > 0)
    est, b0 = np.maximum(0.0, base + delta), np.maximum(0.0, base)
    ox, oy = X - p[0, 0], Y - p[0, 1]
    d2 = ox**2 + oy**2
    k = np.where(cells & (d2 > 0), gpf * g.cell_area / (np.sqrt(d2) * (gd + gpf**2 * d2)), 0.0)
    want = [(k * (est - b0) * ox).sum(), (k * (est - b0) * oy).sum()]
    tru = np.maximum(0.0, true_e)
    l1 = np.where(cells, np.abs(est - tru) - np.abs(b0 - tru), 0.0).sum()
    np.testing.assert_allclose(out[0], [*want, l1], rtol=1e-10, atol=1e-13)
    assert np.all(out[1] == 0.0)


def test_correction_kernels_give_the_same_bits_on_one_thread_and_in_parallel():
    from dfswarm.core.estimate import ALL_CELLS, footprint_tables, local_corrected, pf_correction

    g = dfs.Grid(BOX, 0.1)
    X, Y = g.mesh()
    rng = np.random.default_rng(4)
    dstar = np.maximum(0.0, 1.0 - 0.05 * (X**2 + Y**2))
    base = dstar - 0.8 * FP.evaluate(X - 0.3, Y + 0.2)[0]
    n = 300  # several blocks of agents
    pos, th = rng.uniform(-4.0, 4.0, (n, 2)), np.zeros(n)
    counts = rng.integers(0, 5, n)
    ptr = np.concatenate([[0], np.cumsum(counts)])
    sp = np.zeros((ptr[-1], 5))
    sp[:, 1:3] = np.repeat(pos, counts, axis=0) + rng.normal(0.0, 1.0, (ptr[-1], 2))
    sp[:, 4] = rng.choice([-1.0, 1.0], ptr[-1])
    tabs = footprint_tables([FP], 0.1)
    geo = (g.origin[0], g.origin[1], g.dx, g.dy)
    prm = np.asarray(FP.resolve(0.1).params(0.1), dtype=float)
    ras = np.asarray(FP.resolve(0.1).raster_values(), dtype=float)
    outs = []
    for variant in ("serial", "parallel"):
        pf, loc = np.zeros((n, 3)), np.zeros((n, 5))
        getattr(pf_correction, variant)(
            pos,
            ptr,
            sp,
            *tabs,
            base,
            base - 0.1,
            dstar,
            np.empty((0, 0)),
            g.cell_area,
            *geo,
            0.7,
            1e-3,
            ALL_CELLS,
            pf,
        )
        getattr(local_corrected, variant)(
            0,
            prm,
            ras,
            pos,
            th,
            ptr,
            sp,
            *tabs,
            base,
            dstar,
            np.empty((0, 0)),
            2.0,
            g.cell_area,
            *geo,
            1.0,
            loc,
        )
        outs.append((pf, loc))
    assert np.abs(outs[0][0]).max() > 0 and np.abs(outs[0][1]).max() > 0
    for a, b in zip(*outs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_splat_lists_are_the_same_on_one_thread_and_in_parallel():
    """The lists are counted and filled agent by agent in parallel; every agent's rows land
    where the serial pass puts them (a run with stale, lost and unknown entries)."""
    from dfswarm.core.jit import use_threads

    rng = np.random.default_rng(3)
    pos = rng.uniform(-4.5, 4.5, (120, 2))
    comm = Communication("neighbors", range=6.0, loss=0.05)
    sim, s, _ = run(scenario(positions=pos, comm=comm), 6)
    view = sim.evaluate(s).informed
    agents = np.arange(120)
    got = {}
    for threads in (1, 2):
        use_threads(threads)
        got[threads] = [view.splats(0, agents, None), view.splats(0, agents, np.full(120, 2.0))]
    use_threads(1)
    bases = np.concatenate([got[1][0][0], got[1][1][0]])
    assert got[1][0][2].shape[0] > 120 and (bases == 1).any() and (bases == 0).any()
    for a, b in zip(got[1], got[2], strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("seed", range(4))
def test_components_count_those_of_the_dense_graph(seed):
    """The round's component count against SciPy's on the dense matrix of the active agents."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from dfswarm.sim.communication import _components, adjacency

    rng = np.random.default_rng(seed)
    n = 200
    pos = rng.uniform(0.0, 10.0, (n, 2))
    active = rng.random(n) > (0.0 if seed == 0 else 0.3)
    A = adjacency(Communication("neighbors", range=0.9), pos, active)
    idx = np.flatnonzero(active)
    want = connected_components(csr_matrix(A[np.ix_(idx, idx)]), directed=False)[0]
    assert 1 < want < idx.size  # neither one component nor none linked
    assert _components(A, active, unlimited=False) == want
