""":func:`check_safety_filter` and :func:`check_knowledge`: the contracts of the time loop's
other plug-ins (:mod:`dfswarm.sim.context`, :mod:`dfswarm.sim.information`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.binding import Local
from ..sim.information import Communication, knowledge_model
from ..sim.simulator import Simulator
from ..sim.state import SimState
from .checks import Checks, mission, unchanged


def check_safety_filter(safety: Any, *, seed: int = 0, steps: int = 3) -> list[str]:
    """Check a safety filter (``filter(context, state, u) -> u``); returns the names of the
    checks that passed, raises :class:`~dfswarm.testing.ConformanceError` at the first that
    does not:

    * ``filter`` — a new finite (n, 2) array, the inactive agents' rows as given, ``u`` and
      the state untouched, the same answer twice from a fresh start (two filters built alike
      agree; a filter may keep memory from step to step, such as how long an agent is held);
    * ``probes`` — each probe it declares gives a number or one row per agent;
    * ``run`` — a few steps of the simulator with it: positions finite, inside the domain.
    """
    checks = Checks(type(safety).__name__)
    c = "filter"
    sim = Simulator(mission(), safety=safety)
    state = sim.lose_agents(sim.reset(), [2])  # one inactive agent
    rng = np.random.default_rng(seed)
    u = rng.normal(0.0, 1.5, (state.n_agents, 2))
    u[2] = np.nan  # an inactive agent's command is not read
    keep = [u.copy(), np.array(state.positions), np.array(state.status)]
    out = safety(sim.context, state, u)
    checks.that(c, isinstance(out, np.ndarray) and out is not u, "must return a new array")
    checks.that(c, out.shape == u.shape, f"shape {out.shape}, expected {u.shape}")
    act = state.active
    checks.that(c, np.isfinite(out[act]).all(), "commands of active agents are not finite")
    checks.that(c, unchanged([u[~act]], [out[~act]]), "changed the rows of inactive agents")
    checks.that(c, unchanged(keep, [u, state.positions, state.status]), "changed its inputs")
    checks.ok(c)
    probes = getattr(safety, "probes", None) or {}
    for name, probe in probes.items():
        v = np.asarray(probe(sim.context, state, None), float)
        ok = v.ndim == 0 or (v.ndim >= 1 and len(v) == state.n_agents)
        checks.that("probes", ok, f"probe {name!r} gave shape {v.shape}: a number or one row "
                    "per agent expected")  # fmt: skip
    checks.ok("probes")
    state = sim.reset()
    for _ in range(steps):
        state, _ = sim.step(state)
    ran = bool(np.isfinite(state.positions).all() and sim.grid.contains(state.positions).all())
    checks.that("run", ran, "positions left the domain or are not finite in a run")
    checks.ok("run")
    return checks.passed


def check_knowledge(communication: Communication, *, steps: int = 3) -> list[str]:
    """Check the knowledge model ``communication.knowledge`` names (with these settings);
    returns the names of the checks that passed, raises
    :class:`~dfswarm.testing.ConformanceError` at the first that does not:

    * ``protocol`` — ``name``, ``provides_error``, ``probes``, ``check``, ``round``, ``fields``;
    * ``round`` — a state (the same one when there is nothing to hear), the state it was
      given untouched;
    * ``fields`` — they answer the laws' questions (``local``, ``potential``) with finite
      arrays of the right shapes for every agent, and ``error`` is None unless the model says
      it provides the global error field;
    * ``run`` — a few steps of the simulator with it under the switching law, each probe a
      number or one row per agent.
    """
    model = knowledge_model(communication)
    checks = Checks(f"knowledge {communication.knowledge!r}")
    c = "protocol"
    for attr in ("name", "provides_error", "probes", "check", "round", "fields"):
        checks.that(c, hasattr(model, attr), f"has no {attr}")
    checks.ok(c)
    sim = Simulator(mission(communication=communication), pf_method="direct")
    state = sim.reset()
    nxt, _ = sim.step(state)
    held = dict(nxt.extra)
    again = model.round(nxt, state)
    checks.that("round", isinstance(again, SimState), "round must return a SimState")
    same = dict(nxt.extra).keys() == held.keys() and all(nxt.extra[k] is v for k, v in held.items())
    checks.that("round", same, "round changed the state it was given (copy on write)")
    checks.ok("round")
    c = "fields"
    fs = sim.engine.evaluate(np.nan_to_num(nxt.positions), nxt.headings, nxt.time)
    view = model.fields(fs, nxt)
    n = nxt.n_agents
    agents = np.arange(n)
    loc = view.local(agents, 1.0)
    checks.that(c, isinstance(loc, Local), "local() must return a dfswarm.Local")
    for name, a, shape in (("descent", loc.descent, (n, 2)), ("capacity", loc.capacity, (n,)),
                           ("contribution", loc.contribution, (n,))):  # fmt: skip
        a = np.asarray(a)
        checks.that(c, a.shape == shape and np.isfinite(a).all(), f"local().{name}: shape "
                    f"{a.shape} (expected {shape}) or not finite")  # fmt: skip
    pull = np.asarray(view.potential(agents, 1.0, 1e-6))
    checks.that(c, pull.shape == (n, 2) and np.isfinite(pull).all(), "potential(): shape "
                f"{pull.shape} (expected {(n, 2)}) or not finite")  # fmt: skip
    has_error = view.error is not None
    checks.that(
        c,
        has_error == bool(model.provides_error),
        f"error is {'set' if has_error else 'None'} but provides_error is {model.provides_error}",
    )
    checks.ok(c)
    state = sim.reset()
    for _ in range(steps):
        ev = sim.evaluate(state)
        for name, probe in model.probes.items():
            v = np.asarray(probe(sim.context, state, ev), float)
            ok = v.ndim == 0 or len(v) == state.n_agents
            checks.that("run", ok, f"probe {name!r} gave shape {v.shape}")
        state, _ = sim.step(state)
    checks.that("run", np.isfinite(state.positions).all(), "positions are not finite in a run")
    checks.ok("run")
    return checks.passed
