"""The batched core (dfswarm.sim.batch): every mission of a batch follows, to 1e-12, the
trajectory dfswarm.Simulator gives for it alone, for several batch sizes and thread counts;
finished missions restart clean; bad actions and oversized batches are refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.batch import (
    BatchActionError,
    BatchMemoryError,
    BatchMissionError,
    BatchSim,
    MissionGenerator,
)
from dfswarm.sim.simulator import Simulator


def template(law=None, duration: float = 40.0, spacing: float = 0.4) -> dfs.Scenario:
    """Fig. 4a's five agents and targets on a coarser grid (50² cells: quick)."""
    sc = dfs.load_scenario("fig4a")
    sc = dataclasses.replace(sc, grid=dfs.Grid(sc.grid.bounds, spacing), duration=duration)
    return sc if law is None else dataclasses.replace(sc, law=law)


def run_alone(sc: dfs.Scenario, steps: int, actions=None):
    """(positions, headings, velocities, cost, law command) after each of ``steps`` steps."""
    sim = Simulator(sc)
    st = sim.reset()
    out = []
    for k in range(steps):
        cmd = None if actions is None else actions[k]
        st, _ = sim.step(st, command=cmd)
        ev = sim.evaluate(st)
        out.append((st.positions, st.headings, st.velocities, ev.cost, ev.command))
    return out


def check_batch(bs: BatchSim, scenarios, steps: int, actions=None) -> None:
    alone = [run_alone(sc, steps, None if actions is None else actions[:, b])
             for b, sc in enumerate(scenarios)]  # fmt: skip
    for k in range(steps):
        bs.step(None if actions is None else actions[k])
        for b in range(bs.num):
            p, th, v, cost, u = alone[b][k]
            np.testing.assert_allclose(bs.positions[b], p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(bs.headings[b], th, rtol=0, atol=1e-12)
            np.testing.assert_allclose(bs.velocities[b], v, rtol=0, atol=1e-12)
            np.testing.assert_allclose(bs.u_law[b], u, rtol=0, atol=1e-12)
            assert abs(bs.cost[b] - cost) <= 1e-12 * max(1.0, cost)


LAWS = {
    "switching (cruise)": dfs.SwitchingLaw(cruise_speed=1.0, potential=dfs.PotentialLaw(beta=4)),
    "gradient": dfs.GradientLaw(alpha=2.0),
    "potential": dfs.PotentialLaw(beta=3.0),
}


@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize(("batch", "threads"), [(1, 1), (3, 2), (6, 1)])
def test_batch_equals_simulator(law: str, batch: int, threads: int) -> None:
    gen = MissionGenerator(template(LAWS[law]), seed=7, demand=2)
    scenarios = [gen(i) for i in range(batch)]
    bs = BatchSim(scenarios, threads=threads, auto_reset=False)
    check_batch(bs, scenarios, 25)


VEHICLES = {
    "unicycle": dfs.Unicycle(max_speed=2.0, max_turn_rate=1.5, min_speed=0.2),
    "double integrator": dfs.DoubleIntegrator(max_accel=2.0, max_speed=2.5),
    "double integrator, no speed limit": dfs.DoubleIntegrator(max_accel=4.0),
}


def with_vehicle(sc: dfs.Scenario, vehicle) -> dfs.Scenario:
    g = dataclasses.replace(sc.agents[0], vehicle=vehicle, max_speed=None)
    return dataclasses.replace(sc, agents=[g])


@pytest.mark.parametrize("vehicle", list(VEHICLES))
def test_compiled_vehicle_step_equals_the_model(vehicle: str) -> None:
    """kernel.move_agent restates each model's move(): the same (x, y, θ, v) from the same
    inputs — zero, small and huge commands, agents at and beyond the domain's edge."""
    from dfswarm.sim.batch import core as C
    from dfswarm.sim.batch import kernel as K

    veh, grid = VEHICLES[vehicle], template().grid
    rng = np.random.default_rng(3)
    n = 400
    (x0, x1), (y0, y1) = grid.bounds
    pos = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    pos[:40, 0], pos[40:80, 1] = x1 - 1e-3, y0 + 1e-3  # next to the edge
    th = rng.uniform(-4, 4, n)
    vel = rng.normal(0, 1.5, (n, 2))
    u = rng.normal(0, 3, (n, 2)) * rng.choice([1e-12, 1e-3, 1.0, 50.0], (n, 1))
    u[80:100] = 0.0
    turn = rng.normal(0, 1, n)
    dt = 0.1
    p2, th2, v2 = veh.move(grid, pos.copy(), th.copy(), vel.copy(), u.copy(), turn, dt)
    g = np.zeros(K.N_GAINS)
    C.vehicle_gains(veh, g, ValueError)
    g[K.G_DT] = dt
    for a in range(n):
        out = K.move_agent(g, pos[a, 0], pos[a, 1], th[a], vel[a, 0], vel[a, 1], u[a, 0],
                           u[a, 1], turn[a], x0, x1, y0, y1)  # fmt: skip
        want = (p2[a, 0], p2[a, 1], th2[a], v2[a, 0], v2[a, 1])
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-13, err_msg=f"agent {a}")
    assert (v2 == 0).any() or vehicle == "unicycle"  # an edge stopped a double integrator


@pytest.mark.parametrize("vehicle", list(VEHICLES))
@pytest.mark.parametrize(("batch", "threads"), [(1, 1), (3, 2), (3, 1)])
def test_vehicles_batch_equals_simulator(vehicle: str, batch: int, threads: int) -> None:
    gen = MissionGenerator(with_vehicle(template(LAWS["switching (cruise)"]), VEHICLES[vehicle]),
                           seed=8, demand=2)  # fmt: skip
    scenarios = [gen(i) for i in range(batch)]
    check_batch(BatchSim(scenarios, threads=threads, auto_reset=False), scenarios, 25)


def test_vehicles_under_outside_commands_equal_simulator() -> None:
    """Mixed models in one batch, under random outside commands."""
    gen = MissionGenerator(template(), seed=6)
    scs = [with_vehicle(gen(i), v) for i, v in enumerate(VEHICLES.values())]
    actions = np.random.default_rng(1).uniform(-4, 4, (15, 3, 5, 2))
    check_batch(BatchSim(scs, auto_reset=False), scs, 15, actions)


@pytest.mark.parametrize("vehicle", ["unicycle", "double integrator"])
def test_auto_reset_restarts_headings_and_velocities(vehicle: str) -> None:
    """A finished mission's slot starts the next one with its initial headings and at rest
    (the vehicles' state does not carry over), and then follows it as run alone."""
    sc = with_vehicle(template(duration=0.3), VEHICLES[vehicle])  # 6 steps
    gen = MissionGenerator(sc, seed=12)
    bs = BatchSim(gen, 2)
    for _ in range(5):
        bs.step()
    assert bs.velocities.any() and not np.array_equal(bs.headings, np.zeros((2, 5)))
    _, _, trunc, info = bs.step()
    assert trunc.all() and list(info["done"]) == [0, 1]
    fresh = [gen(2), gen(3)]
    for b, new in enumerate(fresh):
        np.testing.assert_array_equal(bs.positions[b], new.initial_positions)
        np.testing.assert_array_equal(bs.headings[b], new.initial_headings)
        assert not bs.velocities[b].any() and bs.step_count[b] == 0
    check_batch(bs, fresh, 5)


def test_per_mission_gains_and_speed_limits() -> None:
    """Gains, speed limits and dt may differ from mission to mission."""
    base = template()
    scs = []
    for i, (beta, gamma, vmax, dt) in enumerate([(2, 0.3, None, 0.05), (6, 0.5, 0.5, 0.1)]):
        law = dfs.SwitchingLaw(gamma=gamma, potential=dfs.PotentialLaw(beta=beta))
        g = dataclasses.replace(base.agents[0], max_speed=vmax)
        scs.append(dataclasses.replace(MissionGenerator(base, seed=3)(i), law=law, agents=[g],
                                       dt=dt))  # fmt: skip
    check_batch(BatchSim(scs, auto_reset=False), scs, 20)


def test_outside_commands_equal_simulator() -> None:
    gen = MissionGenerator(template(), seed=2)
    scs = [gen(i) for i in range(3)]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-3, 3, (15, 3, 5, 2))
    check_batch(BatchSim(scs, auto_reset=False), scs, 15, actions)


def test_thread_counts_give_the_same_bits() -> None:
    gen = MissionGenerator(template(), seed=4, demand=1)
    a, b = BatchSim(gen, 5, threads=1), BatchSim(gen, 5, threads=2)
    for _ in range(10):
        a.step()
        b.step()
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.cost, b.cost)
    oa, ob = a.observe(), b.observe()
    assert all(np.array_equal(oa[k], ob[k]) for k in oa)


def test_auto_reset_never_leaks_state() -> None:
    """A mission that reaches its duration starts the next generated mission afresh: its
    trajectory is then that of the new mission run alone from t = 0."""
    sc = template(duration=0.25)  # 5 steps
    gen = MissionGenerator(sc, seed=11)
    bs = BatchSim(gen, 2)
    for _ in range(4):
        _, _, trunc, info = bs.step()
        assert not trunc.any() and "done" not in info
    final = bs.positions.copy()
    _, _, trunc, info = bs.step()
    assert trunc.all() and list(info["done"]) == [0, 1]
    assert not np.array_equal(info["final_positions"], final)  # the last step moved them
    # the slots now hold missions 2 and 3 of the generator, at their start
    fresh = [gen(2), gen(3)]
    for b, new in enumerate(fresh):
        np.testing.assert_array_equal(bs.positions[b], new.initial_positions)
        assert not bs.velocities[b].any() and bs.step_count[b] == 0
    check_batch(bs, fresh, 4)


def test_a_list_of_missions_restarts_the_same_one() -> None:
    sc = MissionGenerator(template(duration=0.15), seed=5)(0)
    bs = BatchSim([sc])
    first = []
    for _ in range(3):
        r, *_ = bs.step()
        first.append((bs.positions.copy(), r.copy()))
    np.testing.assert_array_equal(bs.positions[0], sc.initial_positions)
    for p, r in first:
        r2, *_ = bs.step()
        if bs.step_count[0]:
            np.testing.assert_array_equal(bs.positions, p)
        np.testing.assert_array_equal(r2, r)


def test_bad_actions_name_the_mission_and_agent() -> None:
    bs = BatchSim(MissionGenerator(template(), seed=1), 4)
    a = np.zeros((4, 5, 2))
    a[2, 3, 1] = np.nan
    with pytest.raises(BatchActionError, match=r"mission 2, agent 3: velocity is not finite"):
        bs.step(a)
    a[2, 3, 1] = np.inf
    with pytest.raises(BatchActionError, match=r"mission 2, agent 3"):
        bs.step(a)
    with pytest.raises(BatchActionError, match=r"expected shape \(4, 5, 2\).*got \(4, 5\)"):
        bs.step(np.zeros((4, 5)))
    with pytest.raises(BatchActionError, match="array of velocities"):
        bs.step([["a"] * 2] * 5)
    assert (bs.step_count == 0).all()  # nothing moved


def test_a_batch_too_large_is_refused_before_allocating() -> None:
    gen = MissionGenerator(template(), seed=1)
    with pytest.raises(BatchMemoryError, match=r"10,000,000,000 missions .* needs [\d.e+]+ GiB"):
        BatchSim(gen, 10**10)  # would be ~ 10^15 bytes: refused, not attempted
    with pytest.raises(BatchMemoryError, match="needs"):
        BatchSim(gen, 4, max_bytes=1000)


def test_unsupported_missions_are_refused() -> None:
    with pytest.raises(BatchMissionError, match="agent groups"):
        BatchSim([dfs.load_scenario("teams")])
    sc = template()
    other = dataclasses.replace(sc, grid=dfs.Grid(sc.grid.bounds, 0.5))
    with pytest.raises(BatchMissionError, match="shape"):
        BatchSim([sc, other])
    with pytest.raises(BatchMissionError, match="law"):
        BatchSim([dataclasses.replace(sc, law=dfs.make_law("lloyd"))])

    class Hover(dfs.SingleIntegrator):
        name = "hover"

    with pytest.raises(BatchMissionError, match=r"vehicle 'hover'.*double integrator only"):
        BatchSim([with_vehicle(sc, Hover())])


def test_generator_is_seeded_and_varied() -> None:
    gen = MissionGenerator(template(), seed=9, demand=3)
    a, b, c = gen(4), gen(4), gen(5)
    np.testing.assert_array_equal(a.initial_positions, b.initial_positions)
    assert not np.array_equal(a.initial_positions, c.initial_positions)
    assert len(a.tasks[0].regions) == 3
    (_, x1), _ = a.grid.bounds
    assert (np.abs(a.initial_positions) <= x1 - gen.margin).all()
    other = MissionGenerator(template(), seed=10, demand=3)(4)
    assert not np.array_equal(a.target_positions(), other.target_positions())
