"""A PettingZoo ``ParallelEnv`` on a descriptor-function mission: every agent acts on what
it senses, the team is rewarded by the fall of the mission cost J."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pettingzoo import ParallelEnv

from .driver import ActionError, MissionDriver
from .observe import ObservationConfig
from .render import frame
from .spaces import DTYPE, agent_action_space, agent_observation_space


class ParallelSwarmEnv(ParallelEnv):
    """One PettingZoo agent per vehicle of ``scenario`` (a bundled name, a path or a
    :class:`dfswarm.Scenario`), named ``agent_<index>`` in the mission's agent order.

    ``actions``: ``"continuous"`` (a velocity, clipped to the vehicle's speed limit, or
    ``speed_limit`` for vehicles without one) or ``"discrete"`` (stay, or one of eight
    headings at full speed). In a mission with altitudes a continuous action is
    (vx, vy, vz): vz the climb rate, clipped to ±max_climb_rate (or ``speed_limit``), then z
    kept within the vehicle's altitude bounds by the simulator; the observation adds the
    altitude, its bounds and −∂J/∂z (:mod:`dfswarm.envs.observe`). The mission's safety
    filter (``safety``) is applied after them, by the simulator. ``reward``: ``"team"``
    (every agent gets −ΔJ of the step) or
    ``"share"`` (−ΔJ over the cells the agent's footprint reaches). An episode terminates when
    J ≤ ``tolerance`` (default: the scenario's stop tolerance; None there: never) and is
    truncated at the mission's duration. Agents lost in an event are terminated and leave
    ``agents``; agents an event adds join it. ``patch``, ``coarsen``, ``neighbours`` and
    ``comm_range`` size the observation (:mod:`dfswarm.envs.observe`); ``spacing``, ``dt`` and
    ``duration`` override the scenario's.
    """

    metadata: ClassVar[dict] = {
        "name": "dfswarm_mission_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 20,
    }

    def __init__(
        self,
        scenario: Any = "fig4a",
        *,
        actions: str = "continuous",
        reward: str = "team",
        tolerance: float | None = None,
        patch: int = 9,
        coarsen: int | None = None,
        neighbours: int = 4,
        comm_range: float | None = None,
        spacing: float | None = None,
        dt: float | None = None,
        duration: float | None = None,
        speed_limit: float | None = None,
        safety=None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array' (got {render_mode!r})")
        cfg = ObservationConfig(patch, coarsen, neighbours, comm_range)
        self.mission = MissionDriver(
            scenario, actions=actions, reward=reward, tolerance=tolerance, observation=cfg,
            spacing=spacing, dt=dt, duration=duration, safety=safety, speed_limit=speed_limit,
        )  # fmt: skip
        self.render_mode = render_mode
        self.possible_agents = list(self.mission.names)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_space = agent_observation_space(self.mission)
        self._act_spaces = {a: agent_action_space(self.mission, i)
                            for a, i in self._index.items()}  # fmt: skip

    def observation_space(self, agent: str):
        return self._obs_space

    def action_space(self, agent: str):
        return self._act_spaces[agent]

    def agent_index(self, agent: str) -> int:
        """The mission's index of an agent (its row in Simulator arrays)."""
        return self._index[agent]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``seed`` seeds the mission's random losses (None: the
        scenario's own seed) and every agent's action space (agents that join later too);
        the starting poses are the scenario's."""
        self.mission.reset(seed)
        if seed is not None:
            for i, space in enumerate(self._act_spaces.values()):
                space.seed(seed + i)
        self.agents = [self.possible_agents[i] for i in np.flatnonzero(self.mission.active)]
        return self._observations(self.agents), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset()")
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ActionError(f"action for unknown agent {unknown[0]!r}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ActionError(f"no action for {missing[0]} (every live agent needs one)")
        live = set(self.agents)
        idle = [a for a in actions if a not in live]
        if idle:
            raise ActionError(f"action for {idle[0]}, which is not in the mission now")
        m = self.mission
        before = list(self.agents)
        reward = m.step(m.command({self._index[a]: act for a, act in actions.items()}))
        term, trunc = m.done()
        now = {self.possible_agents[i] for i in np.flatnonzero(m.active)}
        keys = before + [a for a in self.possible_agents if a in now and a not in before]
        terminations = {a: term or a not in now for a in keys}
        truncations = {a: trunc and not terminations[a] for a in keys}
        rewards = {a: float(reward[self._index[a]]) for a in keys}
        infos = {a: {"cost": m.current()[1].cost} for a in keys}
        self.agents = [a for a in keys if not (terminations[a] or truncations[a])]
        return self._observations(keys), rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode is None:
            return None
        if self.mission.state is None:
            raise RuntimeError("render() before reset()")
        return frame(self.mission)

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ helpers
    def _observations(self, agents) -> dict[str, dict[str, np.ndarray]]:
        obs = {k: v.astype(DTYPE) for k, v in self.mission.current()[2].items()}  # fresh each step
        return {a: {k: v[self._index[a]] for k, v in obs.items()} for a in agents}

    @property
    def cost(self) -> float:
        """The mission cost J at the current state."""
        return self.mission.current()[1].cost
