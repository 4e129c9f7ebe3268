""":func:`check_law`: the contract of a control law (:class:`dfswarm.Law`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..core.footprints import NO_KERNEL, Footprint, kernel_code
from ..sim.information import Communication
from ..sim.laws import Law, build_law, law_settings, needs_global
from ..sim.simulator import Simulator
from ..sim.state import Mode
from .checks import Checks, ConformanceError, mission, refuses_bad_values, unchanged

MODES = {int(m) for m in Mode} - {int(Mode.INACTIVE)}


def check_law(law: Any, *, footprint: Footprint | None = None, steps: int = 3) -> list[str]:
    """Check a law against its contract on a small mission of seven agents and four targets
    (``footprint``: the agents' DF, a Gaussian by default); returns the names of the checks
    that passed, raises :class:`~dfswarm.testing.ConformanceError` at the first that does not:

    * ``protocol`` — ``name``, ``init``, ``gains`` and ``step`` as :class:`dfswarm.Law` has;
    * ``declared gains`` — rebuilt from its declared parameters it is equal to itself, and a
      value beyond a declared bound is refused;
    * ``global fields`` — ``step`` on :class:`~dfswarm.core.engine.FieldState` gives finite
      (n, 2) commands, (n,) heading rates and a state whose ``mode`` holds mode codes, for all
      agents and for a subset; the same question twice gives the same bits; neither the
      fields' arrays nor the state it was given change;
    * ``decentralised fields`` — under ``gossip`` knowledge that is exact (unlimited range, no
      loss, no delay), the simulator's commands (:class:`~dfswarm.sim.informed.InformedFields`)
      equal the global ones to 1e-9; under one-hop ``neighbors`` knowledge of range 1 they are
      finite. A law that declares ``requires_global()`` is refused there, in one line, instead;
    * ``run`` — ``steps`` steps of the simulator, positions finite;
    * ``command_from`` — for a law that has it (the expert policy's entry), the command from
      the agents' integrals equals the command of ``step``.
    """
    checks = Checks(getattr(law, "name", type(law).__name__))
    _protocol(law, checks)
    _declared(law, checks)
    sc = mission(footprint, law=law)
    _global(law, sc, checks)
    _decentralised(law, footprint, checks)
    sim = Simulator(sc, pf_method="direct")
    state = sim.reset()
    for _ in range(steps):
        state, _ = sim.step(state)
    checks.that("run", np.isfinite(state.positions).all(), "positions are not finite")
    checks.ok("run")
    if callable(getattr(law, "command_from", None)):
        _command_from(law, sc, checks)
    return checks.passed


def _protocol(law: Any, checks: Checks) -> None:
    c = "protocol"
    checks.that(c, isinstance(law, Law), "needs name, init(n), gains() and step(state, fields, "
                "agents) (dfswarm.Law)")  # fmt: skip
    checks.that(
        c, isinstance(law.name, str) and law.name, f"name must be a text (got {law.name!r})"
    )
    gains = law.gains()
    checks.that(c, isinstance(gains, dict), "gains() must return a dict")
    for k, v in gains.items():
        ok = v is None or (isinstance(v, int | float) and np.isfinite(v))
        checks.that(c, ok, f"gains()[{k!r}] = {v!r} is not a finite number or None")
    checks.ok(c)


def _declared(law: Any, checks: Checks) -> None:
    c = "declared gains"
    if dataclasses.is_dataclass(law):
        try:
            again = build_law(type(law), law_settings(law))
        except (TypeError, ValueError) as exc:
            checks.fail(c, f"cannot be rebuilt from its declared gains ({exc})")
        checks.that(c, again == law, f"rebuilt from {law_settings(law)} it differs")
        refuses_bad_values(type(law), law, checks, c)
    checks.ok(c)


def _step(law: Any, fields: Any, agents: np.ndarray, checks: Checks, c: str):
    state = law.init(len(agents))
    out = law.step(state, fields, agents)
    checks.that(c, isinstance(out, tuple) and len(out) == 3, "step must return (u, turn, state)")
    u, turn, new = out
    n = len(agents)
    u, turn = np.asarray(u), np.asarray(turn)
    checks.that(c, u.shape == (n, 2), f"u has shape {u.shape}, expected {(n, 2)}")
    checks.that(c, turn.shape == (n,), f"the heading rate has shape {turn.shape}, expected {(n,)}")
    checks.that(c, np.isfinite(u).all() and np.isfinite(turn).all(), "commands are not finite")
    mode = np.asarray(getattr(new, "mode", None))
    checks.that(c, mode.shape == (n,), "the new state needs a mode array, one per agent")
    checks.that(c, set(np.unique(mode).tolist()) <= MODES, f"modes {np.unique(mode)} are not "
                f"dfswarm.Mode codes {sorted(MODES)}")  # fmt: skip
    return state, u, turn, mode


def _global(law: Any, sc, checks: Checks) -> None:
    c = "global fields"
    fs = sc.fields(sc.initial_positions)
    keep = [np.array(fs.positions), np.array(fs.headings), *(np.array(e) for e in fs.error)]
    agents = np.arange(sc.n_agents)
    state, u, turn, mode = _step(law, fs, agents, checks, c)
    after = [fs.positions, fs.headings, *fs.error]
    checks.that(c, unchanged(keep, after), "changed the fields it read")
    u2, turn2, new2 = law.step(state, fs, agents)
    same = np.array_equal(u, u2) and np.array_equal(turn, turn2)
    checks.that(c, same and np.array_equal(mode, new2.mode), "another answer to the same "
                "question (not pure: hidden state, or the state it was given changed)")  # fmt: skip
    _step(law, fs, agents[::2], checks, c + ", a subset of agents")
    checks.ok(c)


def _decentralised(law: Any, footprint: Footprint | None, checks: Checks) -> None:
    c = "decentralised fields"
    if footprint is not None and kernel_code(footprint) == NO_KERNEL:
        footprint = None  # decentralised knowledge needs compiled DFs: the law on Gaussian ones
        c += " (on Gaussian DFs)"
    exact = Communication("gossip")  # unlimited range, no loss, no delay: exact knowledge
    why = needs_global(law)
    if why is not None:
        try:
            Simulator(mission(footprint, law=law, communication=exact))
        except ValueError as exc:
            msg = str(exc)
            checks.that(c, "\n" not in msg and why in msg, f"refused, but not in one line "
                        f"naming why: {msg!r}")  # fmt: skip
            checks.ok(c + " (refused: " + why + ")")
            return
        checks.fail(c, f"declares {why!r} but the simulator accepted decentralised knowledge")
    ref = Simulator(mission(footprint, law=law), pf_method="direct")
    want = ref.evaluate(ref.reset()).command
    try:
        sim = Simulator(mission(footprint, law=law, communication=exact), pf_method="direct")
        ev = sim.evaluate(sim.reset())
        checks.that(c, ev.informed is not None, "the simulator did not use per-agent fields")
        scale = max(float(np.abs(want).max()), 1e-300)
        checks.close(c, ev.command, want, rtol=1e-9, atol=1e-12 * scale,
                     what="commands under exact gossip against global ones")  # fmt: skip
        partial = Communication("neighbors", range=1.0)
        sim = Simulator(mission(footprint, law=law, communication=partial), pf_method="direct")
        state = sim.reset()
        for _ in range(2):
            ev = sim.evaluate(state)
            checks.that(c, np.isfinite(ev.command).all(), "commands under neighbors: not finite")
            state, _ = sim.step(state)
    except ConformanceError:
        raise
    except Exception as exc:
        checks.fail(c, f"raised {type(exc).__name__}: {exc} (a law that needs the global "
                       "error field declares requires_global())")  # fmt: skip
    checks.ok(c)


def _command_from(law: Any, sc, checks: Checks) -> None:
    from ..sim.laws.switching import demand_near

    c = "command_from"
    fs = sc.fields(sc.initial_positions)
    agents = np.arange(sc.n_agents)
    R = float(getattr(law, "neighborhood", 0.0))
    pot = getattr(law, "potential", law)
    loc = fs.local(agents, R)
    pull = fs.potential(agents, getattr(pot, "gamma_pf", 1.0), getattr(pot, "gamma_d", 1e-6))
    near = demand_near(fs, fs.positions, R / 2) if R > 0 else np.zeros(len(agents), bool)
    u, mode = law.command_from(loc, pull, near)
    u_step, _, st = law.step(law.init(len(agents)), fs, agents)
    scale = max(float(np.abs(u_step).max()), 1e-300)
    checks.close(c, u, u_step, rtol=1e-12, atol=1e-14 * scale, what="command_from against step")
    checks.that(c, np.array_equal(mode, st.mode), "command_from's modes differ from step's")
    checks.ok(c)
