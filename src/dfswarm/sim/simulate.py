"""``simulate()``: reset, step to the end, record — the batch driver of :class:`Simulator`."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from .recorder import Recorder
from .result import Result, last_valid
from .simulator import MAX_STEPS, Simulator
from .state import ACTIVE, LOST, PENDING, STATUS_NAMES

if TYPE_CHECKING:
    from .laws import Law
    from .scenario import Scenario

__all__ = ["ACTIVE", "LOST", "MAX_STEPS", "PENDING", "STATUS_NAMES", "Result", "last_valid",
           "simulate"]  # fmt: skip


def simulate(
    scenario: Scenario,
    law: str | Law | None = None,
    *,
    backend: str = "fast",
    pf_method: str = "auto",
    duration: float | None = None,
    dt: float | None = None,
    record_every: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    simulator: Simulator | None = None,
    threads: int | None = None,
) -> Result:
    """Run a scenario and return its :class:`Result`.

    ``law`` overrides every group's law (a name keeps the group's gains); ``backend`` and
    ``pf_method`` choose the numerical path (see :class:`dfswarm.core.engine.Engine`);
    ``progress(step, steps)`` is called after every step; ``simulator`` runs an already built
    :class:`Simulator` (with its plug-ins) instead; ``threads``: cores for the kernels (None:
    all). Deterministic for a given scenario, whatever ``threads``.
    """
    sim = simulator or Simulator(
        scenario, law, backend=backend, pf_method=pf_method, dt=dt, duration=duration,
        threads=threads,
    )  # fmt: skip
    rec = Recorder(scenario.record_every if record_every is None else record_every)
    state = sim.reset()
    while True:
        ev = sim.evaluate(state)
        done = sim.finished(state) or sim.converged(state)
        rec.record(sim, state, ev, force=done)
        if done:
            break
        state, _ = sim.step(state)
        if progress is not None:
            progress(state.step, sim.steps)
    return rec.result(sim, stopped_early=not sim.finished(state), handover=simulator is None)
