"""A Gymnasium ``Env`` on a descriptor-function mission: one central policy commands every
agent. Spaces have a fixed size N (every agent the mission will ever have); agents not in the
mission now (not yet added by an event, or lost) are masked: ``obs["active"]`` is 0 for them,
their observation rows are 0 and their action rows are ignored."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .driver import ActionError, MissionDriver
from .observe import ObservationConfig
from .render import frame
from .spaces import DTYPE, team_action_space, team_observation_space


class SwarmEnv(gym.Env):
    """The mission ``scenario`` (a bundled name, a path or a :class:`dfswarm.Scenario`) under
    one policy; the options are those of :class:`dfswarm.envs.ParallelSwarmEnv`. The reward
    is −ΔJ of the step (``reward="share"`` is a per-agent reward, so it is not offered here).
    """

    # typed as gymnasium.Env declares it (an attribute, not a ClassVar)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012

    def __init__(
        self,
        scenario: Any = "fig4a",
        *,
        actions: str = "continuous",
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
            scenario, actions=actions, tolerance=tolerance, observation=cfg, spacing=spacing,
            dt=dt, duration=duration, safety=safety, speed_limit=speed_limit,
        )  # fmt: skip
        self.render_mode = render_mode
        self.observation_space = team_observation_space(self.mission)
        self.action_space = team_action_space(self.mission)
        self._ended = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``seed`` also seeds the mission's random losses (None: the
        scenario's own seed); the starting poses are the scenario's."""
        super().reset(seed=seed)
        self.mission.reset(seed)
        self._ended = False
        return self._observation(), self._info()

    def step(self, action):
        if self._ended:
            raise RuntimeError("step() after the episode ended: call reset()")
        m = self.mission
        act = m.active
        if m.actions == "discrete":
            a = np.asarray(action)
            if a.shape != (m.n,):
                raise ActionError(f"action: expected shape ({m.n},) (one move per agent), "
                                  f"got {a.shape}")  # fmt: skip
        else:
            w = m.width
            try:
                a = np.asarray(action, dtype=float)
            except (TypeError, ValueError):
                raise ActionError(f"action: expected an ({m.n}, {w}) array of velocities") \
                    from None  # fmt: skip
            if a.shape != (m.n, w):
                raise ActionError(f"action: expected shape ({m.n}, {w}), got {a.shape}")
        command = m.command({int(i): a[i] for i in np.flatnonzero(act)})
        reward = float(m.step(command)[0])
        terminated, truncated = m.done()
        self._ended = terminated or truncated
        return self._observation(), reward, terminated, truncated, self._info()

    def render(self):
        if self.render_mode is None:
            return None
        if self.mission.state is None:
            raise RuntimeError("render() before reset()")
        return frame(self.mission)

    def _observation(self) -> dict[str, np.ndarray]:
        m = self.mission
        obs = {k: v.astype(DTYPE) for k, v in m.current()[2].items()}
        obs["active"] = m.active.astype(DTYPE)
        return obs

    def _info(self) -> dict[str, Any]:
        state, ev, _ = self.mission.current()
        return {"cost": ev.cost, "time": state.time}
