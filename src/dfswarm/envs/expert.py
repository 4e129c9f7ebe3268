"""The paper's switching law (Eq. 16) as a policy that reads the observations only.

Per agent, from its own observation: C_i^R and ∫D_i (``coverage``) choose the mode; the
gradient mode commands α·``descent`` (Eq. 8), the potential-field mode β·``pull`` (Eq. 15),
raised to the law's cruise speed when weak and no demand is near (``demand_near``).
Only the law's gains are taken from the mission (they are the policy's parameters, not its
state). A pure gradient or potential-field law is followed likewise.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..sim.laws import GradientLaw, PotentialLaw, SwitchingLaw

SENSED = ("descent", "coverage", "pull", "demand_near")  # the only observations it reads


def _law_command(law, descent, coverage, pull, near) -> np.ndarray:
    """(n, 2) commands of ``law`` for rows of observations."""
    if isinstance(law, GradientLaw):
        return law.alpha * descent
    if isinstance(law, PotentialLaw):
        return law.beta * pull
    if isinstance(law, SwitchingLaw):
        weak = coverage[:, 0] <= law.gamma * coverage[:, 1]
        u_pf = law.potential.beta * pull
        c = law.cruise_speed
        if c > 0:  # the law's cruise rule: weak pulls far from any demand raised to c
            sp = np.hypot(u_pf[:, 0], u_pf[:, 1])
            slow = np.flatnonzero((sp > 0) & (sp < c) & (near[:, 0] == 0))
            u_pf[slow] *= (c / sp[slow])[:, None]
        return np.where(weak[:, None], u_pf, law.gradient.alpha * descent)
    raise ValueError(f"expert_policy: no expert for law {getattr(law, 'name', law)!r}")


def expert_policy(env) -> Callable:
    """A policy ``obs -> actions`` for ``env`` (a :class:`ParallelSwarmEnv`, giving a dict of
    actions, or a :class:`SwarmEnv`, giving an (N, 2) array) that commands what the mission's
    law would (continuous actions only)."""
    from .parallel import ParallelSwarmEnv

    base = env.unwrapped
    mission = base.mission
    if mission.actions != "continuous":
        raise ValueError("expert_policy needs actions='continuous'")
    laws = mission.sim.laws
    group = mission.group

    def team(obs: dict[str, np.ndarray]) -> np.ndarray:
        d, c, p, near = (np.asarray(obs[k], dtype=float) for k in SENSED)
        u = np.zeros((len(group), 2))
        for gi, law in enumerate(laws):
            rows = group == gi
            if rows.any():
                u[rows] = _law_command(law, d[rows], c[rows], p[rows], near[rows])
        return u.astype(np.float32)

    if isinstance(base, ParallelSwarmEnv):
        pz = base

        def per_agent(obs: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
            out = {}
            for a, o in obs.items():
                if a not in pz.agents:
                    continue
                law = laws[group[pz.agent_index(a)]]
                rows = [np.asarray(o[k], dtype=float)[None] for k in SENSED]
                out[a] = _law_command(law, *rows)[0].astype(np.float32)
            return out

        return per_agent
    return team
