""":func:`check_vehicle`: the contract of a vehicle model (:class:`dfswarm.Vehicle`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.grid import Grid
from ..sim.dynamics import Vehicle
from ..sim.simulator import Simulator
from .checks import BOX, Checks, mission, rebuilt_equal, refuses_bad_values, unchanged


def check_vehicle(vehicle: Any, *, seed: int = 0, dt: float = 0.05) -> list[str]:
    """Check a vehicle model against its contract; returns the names of the checks that
    passed, raises :class:`~dfswarm.testing.ConformanceError` at the first that does not:

    * ``protocol`` — ``name``, ``max_speed`` and ``move`` as :class:`dfswarm.Vehicle` has;
    * ``move`` — new positions (n, 2), headings (n,) and velocities (n, 2), finite, for
      commands small, large, zero and pointing out of the domain; the inputs untouched; the
      same answer twice;
    * ``stays in Q`` — every position inside the closed domain, agents on its edge included;
    * ``speed limit`` — with a ``max_speed``, no velocity and no step beyond it;
    * ``declared parameters`` — rebuilt from its declared parameters it is equal to itself,
      and a value beyond a declared bound is refused;
    * ``run`` — a few steps of the simulator with a group of these vehicles.
    """
    checks = Checks(getattr(vehicle, "name", type(vehicle).__name__))
    c = "protocol"
    checks.that(c, isinstance(vehicle, Vehicle), "needs name, max_speed and move(grid, positions, "
                "headings, velocities, command, turn, dt) (dfswarm.Vehicle)")  # fmt: skip
    checks.ok(c)
    rng = np.random.default_rng(seed)
    grid = Grid(BOX, 0.5)
    (x0, x1), (y0, y1) = grid.bounds
    n = 24
    pos = rng.uniform(-3.5, 3.5, (n, 2))
    pos[:4] = [[x0, 0.0], [x1, 1.0], [0.5, y0], [x1, y1]]  # on the edge, commanded outwards
    head = rng.uniform(-np.pi, np.pi, n)
    vel = rng.normal(0.0, 0.5, (n, 2))
    cmd = rng.normal(0.0, 2.0, (n, 2)) * rng.choice([0.01, 1.0, 30.0], (n, 1))
    cmd[:4] = [[-50.0, 0.0], [50.0, 20.0], [3.0, -40.0], [10.0, 10.0]]
    cmd[4] = 0.0
    turn = rng.normal(0.0, 1.0, n)
    args = (pos, head, vel, cmd, turn)
    keep = [np.array(a) for a in args]
    out = vehicle.move(grid, *args, dt)
    c = "move"
    checks.that(c, isinstance(out, tuple) and len(out) == 3, "move must return (positions, "
                "headings, velocities)")  # fmt: skip
    p, h, v = (np.asarray(a, float) for a in out)
    for name, a, shape in (("positions", p, (n, 2)), ("headings", h, (n,)),
                           ("velocities", v, (n, 2))):  # fmt: skip
        checks.that(c, a.shape == shape, f"{name} have shape {a.shape}, expected {shape}")
        checks.that(c, np.isfinite(a).all(), f"{name} are not finite")
    checks.that(c, unchanged(keep, args), "changed its inputs")
    again = vehicle.move(grid, *args, dt)
    same = all(np.array_equal(a, b) for a, b in zip(out, again, strict=True))
    checks.that(c, same, "another answer to the same question (not pure)")
    checks.ok(c)
    out_of_q = np.flatnonzero(~grid.contains(p))
    if out_of_q.size:
        i = int(out_of_q[0])
        checks.fail("stays in Q", f"agent {i} went from {pos[i]} to {p[i]}, outside {BOX}")
    checks.ok("stays in Q")
    vmax = vehicle.max_speed
    if vmax is not None:
        c = "speed limit"
        speed = np.hypot(v[:, 0], v[:, 1])
        step = np.hypot(*(p - pos).T)
        checks.that(c, (speed <= vmax * (1 + 1e-12)).all(), f"a velocity of {speed.max():.6g} "
                    f"beyond max_speed {vmax:g}")  # fmt: skip
        checks.that(c, (step <= vmax * dt * (1 + 1e-12)).all(), f"a step of {step.max():.6g} "
                    f"beyond max_speed·dt = {vmax * dt:g}")  # fmt: skip
        checks.ok(c)
    c = "declared parameters"
    rebuilt_equal(vehicle, lambda values: type(vehicle)(**values), checks, c)
    refuses_bad_values(type(vehicle), vehicle, checks, c)
    checks.ok(c)
    sim = Simulator(mission(vehicle=vehicle))
    state = sim.reset()
    for _ in range(3):
        state, _ = sim.step(state)
    ok = np.isfinite(state.positions).all() and sim.grid.contains(state.positions).all()
    checks.that("run", ok, "positions left the domain or are not finite in a run")
    checks.ok("run")
    return checks.passed
