"""The batched missions in VMAS's multi-agent layout: :class:`MultiAgentVectorEnv`.

VMAS (``vmas.make_env``) gives, for ``num_envs`` copies of a scenario, one entry per agent:
``reset()`` and ``step(actions)`` return a list of (num_envs, obs_dim) observations, a list of
(num_envs,) rewards, (num_envs,) dones and a list of per-agent info dicts; ``actions`` is a
list of (num_envs, 2) arrays; ``reset_at(i)`` restarts one copy. This class has that
interface, so training code written for VMAS runs with its scenario swapped. An agent's
observation is its row of every array of :mod:`dfswarm.envs.observe`, flattened and joined in
the order of :attr:`MultiAgentVectorEnv.layout`. Every agent is rewarded with the team's −ΔJ.
Copies are not restarted on their own (as in VMAS): call ``reset_at`` for those done.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .spaces import DTYPE, _shapes
from .vector import BatchedMissions, require_torch


class MultiAgentVectorEnv:
    """``num_envs`` missions with VMAS's per-agent lists (options: those of
    :class:`dfswarm.envs.VectorSwarmEnv`; ``as_torch``: torch tensors)."""

    def __init__(self, scenario: Any = "fig4a", num_envs: int = 32, *, as_torch: bool = False,
                 **options: Any) -> None:  # fmt: skip
        from gymnasium import spaces

        self._torch = require_torch() if as_torch else None
        options.setdefault("auto_reset", False)
        self.missions = BatchedMissions(scenario, num_envs, **options)
        self.num_envs = self.missions.num_envs
        self.n_agents = self.missions.batch.n
        self.agents = list(self.missions.driver.names)
        shapes = _shapes(self.missions.driver)
        self.layout: list[tuple[str, tuple[int, ...]]] = sorted(shapes.items())
        self.obs_dim = sum(math.prod(s) for _, s in self.layout)
        big = np.float32(1e9)
        s = self.missions.speed
        self.observation_space = spaces.Tuple(
            [spaces.Box(-big, big, (self.obs_dim,), DTYPE) for _ in range(self.n_agents)]
        )
        self.action_space = spaces.Tuple(
            [spaces.Box(-float(s[i]), float(s[i]), (2,), DTYPE) for i in range(self.n_agents)]
        )

    def _t(self, x):
        return x if self._torch is None else self._torch.from_numpy(np.ascontiguousarray(x))

    def _obs(self) -> list:
        obs = self.missions.batch.observe()
        flat = np.concatenate(
            [obs[k].reshape(self.num_envs, self.n_agents, -1) for k, _ in self.layout], axis=2
        )
        return [self._t(flat[:, i]) for i in range(self.n_agents)]

    def reset(self, seed: int | None = None) -> list:
        """New missions in every copy (``seed``: the first ones of the generator seeded so;
        None: its next ones); the per-agent observations."""
        if seed is None:
            self.missions.batch.reset()
        else:
            self.missions.reseed(seed)
        return self._obs()

    def reset_at(self, index: int, return_observations: bool = True):
        """Restart copy ``index`` with the next generated mission."""
        if not 0 <= int(index) < self.num_envs:
            raise IndexError(f"reset_at: index {index} not in 0 … {self.num_envs - 1}")
        self.missions.batch.reset([int(index)])
        return self._obs() if return_observations else None

    def step(self, actions) -> tuple[list, list, Any, list]:
        """``actions``: one (num_envs, 2) array per agent. Returns (observations, rewards,
        dones, infos), each a per-agent list except dones (num_envs,)."""
        if len(actions) != self.n_agents:
            from .driver import ActionError

            raise ActionError(f"actions: expected a list of {self.n_agents} (num_envs, 2) "
                              f"arrays (one per agent), got {len(actions)}")  # fmt: skip
        parts = [a.detach().cpu().numpy() if hasattr(a, "detach") else a for a in actions]
        try:
            a = np.stack([np.asarray(p, dtype=float) for p in parts], axis=1)
        except (TypeError, ValueError) as exc:
            from .driver import ActionError

            raise ActionError(f"actions: each agent's must be a (num_envs, 2) array ({exc})"
                              ) from None  # fmt: skip
        u = self.missions.commands(a)
        reward, term, trunc, _ = self.missions.batch.step(u, checked=True)
        r = self._t(reward.astype(DTYPE))
        info = self.missions.infos()
        return self._obs(), [r] * self.n_agents, self._t(term | trunc), [info] * self.n_agents
