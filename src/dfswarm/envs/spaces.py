"""The Gymnasium spaces of the environments (one agent's, and the whole team's)."""

from __future__ import annotations

import numpy as np

from .driver import MOVES, MissionDriver
from .observe import UNBOUNDED, VECTOR_KEYS

DTYPE = np.float32


def _shapes(mission: MissionDriver) -> dict[str, tuple[int, ...]]:
    cfg = mission.observer.config
    k, m = cfg.patch, cfg.neighbours
    shapes: dict[str, tuple[int, ...]] = {key: (2,) for key in VECTOR_KEYS}
    shapes.update(
        error=(k, k), desired=(k, k), neighbours=(m, 2), neighbour_mask=(m,), demand_near=(1,)
    )
    if mission.aerial:
        shapes.update(altitude=(1,), altitude_range=(2,), descent_z=(1,))
    return shapes


def _bounds(mission: MissionDriver) -> dict[str, tuple[np.ndarray | float, np.ndarray | float]]:
    """(low, high) of every observation of one agent."""
    (x0, x1), (y0, y1) = mission.sim.grid.bounds
    v, big = float(mission.speed.max()), UNBOUNDED
    out: dict[str, tuple[np.ndarray | float, np.ndarray | float]]
    out = {key: (-big, big) for key in ("descent", "pull")}
    out.update(
        position=(np.array([x0, y0]), np.array([x1, y1])),
        velocity=(-v, v),
        heading=(-1.0, 1.0),
        coverage=(-big, big),  # C_i^R can be < 0 where others over-cover
        error=(0.0, big),
        desired=(0.0, big),
        neighbours=(np.array([x0 - x1, y0 - y1]), np.array([x1 - x0, y1 - y0])),
        neighbour_mask=(0.0, 1.0),
        demand_near=(0.0, 1.0),
    )
    if mission.aerial:
        tops = [lim.max_altitude for lim in mission.sim.altitude_limits]
        top = big if None in tops else float(max(t for t in tops if t is not None))
        out.update(altitude=(0.0, top), altitude_range=(0.0, big), descent_z=(-big, big))
    return out


def _box(low, high, shape):
    from gymnasium import spaces

    low = np.broadcast_to(np.asarray(low, dtype=DTYPE), shape)
    high = np.broadcast_to(np.asarray(high, dtype=DTYPE), shape)
    return spaces.Box(low.copy(), high.copy(), dtype=DTYPE)


def agent_observation_space(mission: MissionDriver):
    """One agent's observation: a Dict of float32 Boxes (see :mod:`dfswarm.envs.observe`)."""
    from gymnasium import spaces

    bounds = _bounds(mission)
    return spaces.Dict({key: _box(*bounds[key], shape) for key, shape in _shapes(mission).items()})


def agent_action_space(mission: MissionDriver, i: int):
    """Agent ``i``'s action: a velocity within its speed limit (in an altitude mission with
    a third component, the climb rate within ±max_climb_rate), or one of the moves."""
    from gymnasium import spaces

    if mission.actions == "discrete":
        return spaces.Discrete(len(MOVES))
    high = mission.action_high[i].astype(DTYPE)
    return spaces.Box(-high, high, dtype=DTYPE)


def team_observation_space(mission: MissionDriver):
    """Every agent's observation stacked (leading dimension N) and ``active`` (N,): 1 for an
    agent that is in the mission now, 0 for one not yet added or lost (its rows are 0)."""
    from gymnasium import spaces

    n = mission.n
    bounds = _bounds(mission)
    parts = {key: _box(*bounds[key], (n, *shape)) for key, shape in _shapes(mission).items()}
    parts["active"] = spaces.Box(0.0, 1.0, (n,), DTYPE)
    return spaces.Dict(parts)


def team_action_space(mission: MissionDriver):
    """(N, 2) velocities, (N, 3) with the climb rates in an altitude mission (rows of
    inactive agents are ignored), or N moves."""
    from gymnasium import spaces

    if mission.actions == "discrete":
        return spaces.MultiDiscrete(np.full(mission.n, len(MOVES)))
    s = mission.action_high.astype(DTYPE)
    return spaces.Box(-s, s, dtype=DTYPE)
