"""The Gymnasium spaces of the environments (one agent's, and the whole team's)."""

from __future__ import annotations

import numpy as np

from .mission import MOVES, Mission
from .observe import VECTOR_KEYS

DTYPE = np.float32


def _shapes(mission: Mission) -> dict[str, tuple[int, ...]]:
    cfg = mission.observer.config
    k, m = cfg.patch, cfg.neighbours
    shapes = {key: (2,) for key in VECTOR_KEYS}
    shapes.update(error=(k, k), desired=(k, k), neighbours=(m, 2), neighbour_mask=(m,))
    return shapes


def _low(key: str) -> float:
    return 0.0 if key in ("error", "desired", "neighbour_mask") else -np.inf


def _high(key: str) -> float:
    return 1.0 if key == "neighbour_mask" else np.inf


def agent_observation_space(mission: Mission):
    """One agent's observation: a Dict of float32 Boxes (see :mod:`dfswarm.envs.observe`)."""
    from gymnasium import spaces

    return spaces.Dict({key: spaces.Box(_low(key), _high(key), shape, DTYPE)
                        for key, shape in _shapes(mission).items()})  # fmt: skip


def agent_action_space(mission: Mission, i: int):
    """Agent ``i``'s action: a velocity within its speed limit, or one of the moves."""
    from gymnasium import spaces

    if mission.actions == "discrete":
        return spaces.Discrete(len(MOVES))
    s = float(mission.speed[i])
    return spaces.Box(-s, s, (2,), DTYPE)


def team_observation_space(mission: Mission):
    """Every agent's observation stacked (leading dimension N) and ``active`` (N,): 1 for an
    agent that is in the mission now, 0 for one not yet added or lost (its rows are 0)."""
    from gymnasium import spaces

    n = mission.n
    parts = {key: spaces.Box(_low(key), _high(key), (n, *shape), DTYPE)
             for key, shape in _shapes(mission).items()}  # fmt: skip
    parts["active"] = spaces.Box(0.0, 1.0, (n,), DTYPE)
    return spaces.Dict(parts)


def team_action_space(mission: Mission):
    """(N, 2) velocities (rows of inactive agents are ignored), or N moves."""
    from gymnasium import spaces

    if mission.actions == "discrete":
        return spaces.MultiDiscrete(np.full(mission.n, len(MOVES)))
    s = np.repeat(mission.speed[:, None], 2, axis=1).astype(DTYPE)
    return spaces.Box(-s, s, dtype=DTYPE)
