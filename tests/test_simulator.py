"""The stepwise Simulator: immutable states, outside commands, carried law state, and changes
while running checked against missions that start that way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.laws import LawState
from dfswarm.sim.state import Mode, Status

BOX = ((-6.0, 6.0), (-6.0, 6.0))
FP = dfs.GaussianFootprint(1.0, 1.0, 2.0)


def mission(targets=((2.0, 1.0), (-2.0, -1.0)), positions=((4.0, 4.0), (-4.0, 3.0), (0, -4.0)),
            **kw) -> dfs.Scenario:  # fmt: skip
    task = dfs.Task("t", [dfs.Target(FP, p) for p in targets])
    return dfs.Scenario(dfs.Grid(BOX, 0.1), [dfs.AgentGroup(np.array(positions), FP)], [task],
                        duration=2.0, dt=0.05, **kw)  # fmt: skip


def test_a_hand_written_loop_gives_simulates_record():
    sc = mission()
    res = dfs.simulate(sc)
    sim = dfs.Simulator(sc)
    state = sim.reset()
    costs, positions = [], []
    while True:
        ev = sim.evaluate(state)
        costs.append(ev.cost)
        positions.append(np.array(state.positions))
        if sim.finished(state):
            break
        state, info = sim.step(state)
        assert info.cost == costs[-1]
    np.testing.assert_array_equal(res.cost, costs)
    np.testing.assert_array_equal(res.positions, positions)


def test_states_are_immutable_and_stepping_one_twice_gives_the_same_next_state():
    sim = dfs.Simulator(mission())
    s0 = sim.reset()
    with pytest.raises(ValueError):
        s0.positions[0, 0] = 1.0
    a, _ = sim.step(s0)
    b, _ = sim.step(s0)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.time == pytest.approx(0.05) and s0.time == 0.0
    np.testing.assert_array_equal(s0.positions, mission().initial_positions)


def test_an_outside_command_drives_one_agent_while_the_others_follow_the_law():
    sim = dfs.Simulator(mission())
    s = sim.reset()
    law = sim.evaluate(s).command.copy()
    nxt, info = sim.step(s, command={0: (1.0, -0.5)})
    np.testing.assert_allclose(nxt.positions[0], s.positions[0] + 0.05 * np.array([1.0, -0.5]))
    np.testing.assert_allclose(nxt.positions[1:], s.positions[1:] + 0.05 * law[1:], rtol=1e-14)
    assert info.mode[0] == Mode.EXTERNAL and (info.mode[1:] != Mode.EXTERNAL).all()
    # the same through an (n, 2) array whose NaN rows leave agents to their law
    cmd = np.full((3, 2), np.nan)
    cmd[0] = (1.0, -0.5)
    other, _ = sim.step(s, command=cmd)
    np.testing.assert_array_equal(other.positions, nxt.positions)


@pytest.mark.parametrize(
    "command, message",
    [
        (np.zeros((2, 2)), "expected shape (3, 2)"),
        ({5: (0.0, 0.0)}, "agent 5 does not exist"),
        ({1: (np.nan, 0.0)}, "agent 1: velocity is not finite"),
        ({0: (1.0, 2.0, 3.0)}, "(vx, vy)"),
    ],
)
def test_bad_commands_are_refused_with_a_message_naming_the_field(command, message):
    sim = dfs.Simulator(mission())
    with pytest.raises(dfs.CommandError) as err:
        sim.step(sim.reset(), command=command)
    assert str(err.value).startswith("command: ") and message in str(err.value)


def test_a_lost_agent_cannot_be_commanded_and_stops_counting():
    sc = mission()
    sim = dfs.Simulator(sc)
    s = sim.lose_agents(sim.reset(), [1])
    assert s.status[1] == Status.LOST
    with pytest.raises(dfs.CommandError, match="agent 1 is lost"):
        sim.step(s, command={1: (0.0, 0.0)})
    ev = sim.evaluate(s)
    assert ev.mode[1] == Mode.INACTIVE
    keep = sc.initial_positions[[0, 2]]
    two = mission(positions=keep)
    assert ev.cost == pytest.approx(two.cost(keep), rel=1e-12)


def test_moving_a_target_mid_run_gives_the_fields_of_a_mission_that_starts_with_it_there():
    sim = dfs.Simulator(mission())
    s = sim.reset()
    for _ in range(5):
        s, _ = sim.step(s)
    before = sim.evaluate(s).cost
    sim.move_target("t", 1, (-1.0, 3.0))
    ev = sim.evaluate(s)
    fresh = mission(targets=((2.0, 1.0), (-1.0, 3.0)))
    fs = fresh.fields(s.positions)
    np.testing.assert_allclose(ev.fields.desired[0], fs.desired[0], atol=1e-15)
    np.testing.assert_allclose(ev.fields.error[0], fs.error[0], atol=1e-15)
    assert ev.cost == pytest.approx(fs.cost, rel=1e-12) and ev.cost != pytest.approx(before)
    np.testing.assert_allclose(ev.command, fresh.control(s.positions), rtol=1e-12, atol=1e-15)
    # and the next steps keep following the moved target: the run matches the fresh one
    a, b = s, s
    fresh_sim = dfs.Simulator(fresh)
    for _ in range(10):
        a, _ = sim.step(a)
        b, _ = fresh_sim.step(b)
    np.testing.assert_allclose(a.positions, b.positions, rtol=1e-12, atol=1e-14)


def test_adding_and_removing_targets_and_regions_matches_fresh_missions():
    sim = dfs.Simulator(mission())
    s = sim.reset()
    i = sim.add_target(0, dfs.Target(FP, (0.0, 3.0)))
    assert i == 2
    three = mission(targets=((2.0, 1.0), (-2.0, -1.0), (0.0, 3.0)))
    assert sim.evaluate(s).cost == pytest.approx(three.cost(s.positions), rel=1e-12)
    sim.remove_target(0, 0)
    two = mission(targets=((-2.0, -1.0), (0.0, 3.0)))
    assert sim.evaluate(s).cost == pytest.approx(two.cost(s.positions), rel=1e-12)
    disk = dfs.DiskRegion((3.0, -3.0), 1.5, level=0.5)
    sim.add_region("t", disk)
    task = dfs.Task("t", [dfs.Target(FP, p) for p in ((-2.0, -1.0), (0.0, 3.0))], [disk])
    with_region = dfs.Scenario(dfs.Grid(BOX, 0.1), mission().agents, [task])
    fs = with_region.fields(s.positions)
    ev = sim.evaluate(s)
    np.testing.assert_allclose(ev.fields.desired[0], fs.desired[0], atol=1e-15)
    assert ev.cost == pytest.approx(fs.cost, rel=1e-12)
    sim.remove_region("t", 0)
    assert sim.evaluate(s).cost == pytest.approx(two.cost(s.positions), rel=1e-12)
    # the recording keeps one column per target, NaN where a target did not exist
    res = dfs.simulate(mission(), simulator=sim)
    assert res.target_positions.shape[1] == 2  # the run restarted from reset: tasks as edited


def test_agents_added_while_running_join_the_fields_and_the_record():
    sc = mission()
    sim = dfs.Simulator(sc)
    rec = dfs.Recorder()
    s = sim.reset()
    rec.record(sim, s, sim.evaluate(s))
    s, _ = sim.step(s)
    s = sim.add_agents(s, [[1.0, 1.0]], footprint=FP)
    assert s.n_agents == 4 and s.status[3] == Status.ACTIVE
    ev = sim.evaluate(s)
    four = mission(positions=np.vstack([s.positions[:3], [[1.0, 1.0]]]))
    assert ev.cost == pytest.approx(four.cost(s.positions), rel=1e-12)
    rec.record(sim, s, ev)
    res = rec.result(sim)
    assert res.positions.shape == (2, 4, 2)
    assert np.isnan(res.positions[0, 3]).all() and res.status[0, 3] == Status.PENDING
    np.testing.assert_array_equal(res.positions[1, 3], [1.0, 1.0])
    with pytest.raises(ValueError, match="outside the domain"):
        sim.add_agents(s, [[100.0, 0.0]], footprint=FP)


def test_changing_the_law_and_gains_while_running():
    sim = dfs.Simulator(mission())
    s = sim.reset()
    sim.set_law("gradient")
    ev = sim.evaluate(s)
    assert (ev.mode == Mode.GRADIENT).all()
    u1 = ev.command.copy()
    sim.set_gains(alpha=2.0)
    np.testing.assert_allclose(sim.evaluate(s).command, 2.0 * u1, rtol=1e-12)


@dataclass(frozen=True)
class _Counting:
    """A law whose state counts its steps: proves the simulator carries law state."""

    name: str = "counting"

    def gains(self):
        return {}

    def init(self, n):
        return _CountState(np.full(n, Mode.GRADIENT, np.int8), 0)

    def step(self, state, field, agents):
        n = len(agents)
        u = np.tile([state.count + 1.0, 0.0], (n, 1))
        return u, np.zeros(n), _CountState(np.full(n, Mode.GRADIENT, np.int8), state.count + 1)


@dataclass(frozen=True)
class _CountState(LawState):
    count: int = 0


def test_law_state_is_carried_from_step_to_step():
    sim = dfs.Simulator(mission(), law=_Counting())
    s = sim.reset()
    x0 = s.positions[0, 0]
    for _ in range(3):
        s, _ = sim.step(s)
    # commands 1, 2, 3 units/s for 0.05 s each
    assert s.positions[0, 0] == pytest.approx(x0 + 0.05 * (1 + 2 + 3))


def test_random_losses_follow_the_seed():
    sc = mission(random_losses=dfs.RandomLosses(rate=2.0, seed=3))
    runs = []
    for seed in (None, None, 4):
        sim = dfs.Simulator(sc)
        s = sim.reset(seed=seed)
        for _ in range(20):
            s, _ = sim.step(s)
        runs.append(np.array(s.status))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert (runs[0] == Status.LOST).any()
    res = dfs.simulate(sc)
    np.testing.assert_array_equal(res.status[20], runs[0])


def test_a_non_finite_command_stops_the_run_with_the_step_and_quantity():
    class Blowup(_Counting):
        def step(self, state, field, agents):
            u, w, st = super().step(state, field, agents)
            return (u + np.inf if st.count >= 2 else u), w, st

    sim = dfs.Simulator(mission(), law=Blowup())
    s = sim.reset()
    s, _ = sim.step(s)
    with pytest.raises(dfs.SimulationError, match=r"step 1 .*velocity command is not finite"):
        sim.step(s)
