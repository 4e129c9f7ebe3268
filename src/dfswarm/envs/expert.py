"""The paper's laws (Eq. 8, 15, 16) as a policy that reads the observations only.

Per agent, from its own observation: ``descent`` (−∂J/∂p), ``coverage`` (C_i^R, ∫D_i),
``pull`` (Eq. 15 with β = 1) and ``demand_near`` are the quantities the law's own
``command_from`` turns into its command — the same function its ``step`` uses, so the expert
is the law, not a copy of it (the switching rule, the gains, the cruise speed). Only the law's
gains are taken from the mission (they are the policy's parameters, not its state).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core.binding import Local

SENSED = ("descent", "coverage", "pull", "demand_near")  # the only observations it reads


def _law_command(law, descent, coverage, pull, near, gain=None, descent_z=None) -> np.ndarray:
    """(n, 2) commands of ``law`` for rows of observations; (n, 3) with the climb rates
    (:func:`dfswarm.sim.altitude.climb_rates` of ``descent_z``, its ``gain``) when given."""
    command_from = getattr(law, "command_from", None)
    if command_from is None:
        raise ValueError(f"expert_policy: no expert for law {getattr(law, 'name', law)!r}")
    loc = Local(descent, np.zeros(len(descent)), coverage[:, 1], coverage[:, 0])
    u, mode = command_from(loc, pull, near[:, 0] != 0)
    if descent_z is None:
        return u
    from ..sim.altitude import climb_rates

    climb = climb_rates(descent_z[:, 0], mode, [np.arange(len(u))], [gain])
    return np.column_stack([u, climb])


def expert_policy(env) -> Callable:
    """A policy ``obs -> actions`` for ``env`` (a :class:`ParallelSwarmEnv`, giving a dict of
    actions, or a :class:`SwarmEnv`, giving an (N, 2) array) that commands what the mission's
    law would (continuous actions only). In an altitude mission the command is 3-D: the
    law's climb rate, gain · (−∂J/∂z) from the ``descent_z`` observation (0 where the law
    holds the altitude)."""
    from .parallel import ParallelSwarmEnv

    base = env.unwrapped
    mission = base.mission
    if mission.actions != "continuous":
        raise ValueError("expert_policy needs actions='continuous'")
    laws = mission.sim.laws
    group = mission.group
    aerial = mission.aerial
    gains = [g if grp.altitudes is not None else 0.0 for g, grp in
             zip(mission.sim.altitude_gains, mission.sim.groups, strict=True)]  # fmt: skip

    def team(obs: dict[str, np.ndarray]) -> np.ndarray:
        d, c, p, near = (np.asarray(obs[k], dtype=float) for k in SENSED)
        dz = np.asarray(obs["descent_z"], dtype=float) if aerial else None
        u = np.zeros((len(group), mission.width))
        for gi, law in enumerate(laws):
            rows = group == gi
            if rows.any():
                z = None if dz is None else dz[rows]
                u[rows] = _law_command(law, d[rows], c[rows], p[rows], near[rows], gains[gi], z)
        return u.astype(np.float32)

    if isinstance(base, ParallelSwarmEnv):
        pz = base

        def per_agent(obs: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
            out = {}
            for a, o in obs.items():
                if a not in pz.agents:
                    continue
                gi = group[pz.agent_index(a)]
                d, c, p, near = (np.asarray(o[k], dtype=float)[None] for k in SENSED)
                z = np.asarray(o["descent_z"], dtype=float)[None] if aerial else None
                u = _law_command(laws[gi], d, c, p, near, gains[gi], z)
                out[a] = u[0].astype(np.float32)
            return out

        return per_agent
    return team
