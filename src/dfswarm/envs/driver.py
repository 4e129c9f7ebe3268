"""The part both learning environments share: a mission driven through
:class:`dfswarm.Simulator` from outside — actions become velocity commands, each step's
evaluation becomes observations and rewards. It never steps time itself: every step is one
``Simulator.step`` (outside commands, then the safety filter, then the vehicles)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..sim.simulator import CommandError, Evaluation, Simulator
from ..sim.state import SimState, Status
from .observe import ObservationConfig, Observer

# A vehicle with no speed limit is given this one for the action space (length units/s):
# the laws of the bundled missions stay below 12 (measured), so it clips none of them.
DEFAULT_SPEED = 20.0
ACTION_KINDS = ("continuous", "discrete")
REWARDS = ("team", "share")
# the discrete moves: stay, then eight headings 45° apart at full speed
MOVES = np.vstack([[0.0, 0.0], [[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4]])


class ActionError(ValueError):
    """An action that cannot be applied (wrong shape, not finite, unknown agent)."""


def require_rl() -> None:
    """Fail with a message that names the extra when Gymnasium or PettingZoo are missing."""
    import importlib.util

    missing = [m for m in ("gymnasium", "pettingzoo") if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(f"dfswarm.envs needs {' and '.join(missing)}: pip install 'dfswarm[rl]'")


def resolve_scenario(scenario, spacing: float | None = None):
    """A Scenario from a bundled name, a path or a Scenario
    (:func:`dfswarm.mission.load.resolve_scenario`); ``spacing`` re-grids it."""
    from ..mission.load import resolve_scenario

    scenario = resolve_scenario(scenario)
    if spacing is not None:
        from ..core.grid import Grid

        scenario = dataclasses.replace(scenario, grid=Grid(scenario.grid.bounds, float(spacing)))
    return scenario


class MissionDriver:
    """A scenario, its simulator and observer, and the current state of one episode."""

    def __init__(
        self,
        scenario,
        *,
        actions: str = "continuous",
        reward: str = "team",
        tolerance: float | None = None,
        observation: ObservationConfig | None = None,
        spacing: float | None = None,
        dt: float | None = None,
        duration: float | None = None,
        safety=None,
        speed_limit: float | None = None,
    ) -> None:
        if actions not in ACTION_KINDS:
            raise ValueError(f"actions must be one of {ACTION_KINDS} (got {actions!r})")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS} (got {reward!r})")
        self.scenario = resolve_scenario(scenario, spacing)
        self.sim = Simulator(self.scenario, dt=dt, duration=duration, safety=safety)
        self.observer = Observer(self.sim, observation or ObservationConfig())
        self.actions = actions
        self.reward = reward
        tol = self.scenario.stop_tolerance if tolerance is None else float(tolerance)
        self.tolerance = tol
        groups = self.sim.groups
        self.group = np.concatenate([np.full(len(g), i) for i, g in enumerate(groups)])
        self.n = len(self.group)
        fallback = DEFAULT_SPEED if speed_limit is None else float(speed_limit)
        per_group = [v.max_speed or fallback for v in self.sim.vehicles]
        self.speed = np.array([per_group[g] for g in self.group], dtype=float)
        # altitude missions: a third action component, the climb rate (0 for agents whose
        # group flies at no altitude; a vehicle with no max_climb_rate gets the fallback)
        self.aerial = bool(self.sim.aerial)
        self.width = 3 if self.aerial else 2
        climb = [(lim.max_climb_rate or fallback) if g.altitudes is not None else 0.0
                 for g, lim in zip(groups, self.sim.altitude_limits, strict=True)]  # fmt: skip
        self.climb = np.array([climb[g] for g in self.group], dtype=float)
        cols = [self.speed, self.speed] + ([self.climb] if self.aerial else [])
        self.action_high = np.stack(cols, axis=1)  # (n, width) the action bounds
        self.names = [f"agent_{i}" for i in range(self.n)]
        self.state: SimState | None = None  # set by reset()
        self.evaluation: Evaluation | None = None
        self.obs: dict[str, np.ndarray] | None = None
        self._cost_map: np.ndarray | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None):
        """Start an episode; ``seed`` seeds the random losses (None: the scenario's seed)."""
        self.state = state = self.sim.reset(seed=seed)
        return self._observe(state)

    def current(self) -> tuple[SimState, Evaluation, dict[str, np.ndarray]]:
        """The current state, its evaluation and the observations (after :meth:`reset`)."""
        if self.state is None or self.evaluation is None or self.obs is None:
            raise RuntimeError("reset() first")
        return self.state, self.evaluation, self.obs

    def _observe(self, state: SimState) -> dict[str, np.ndarray]:
        self.evaluation = ev = self.sim.evaluate(state)
        self.obs = obs = self.observer.observe(state, ev)
        self._cost_map = self.cost_map(ev) if self.reward == "share" else None
        return obs

    def step(self, command: np.ndarray) -> np.ndarray:
        """One simulator step under ``command`` ((n, width), NaN rows: the law's); returns the
        per-agent reward (−ΔJ, or each agent's share of it)."""
        state, ev, _ = self.current()
        before, map_before = ev.cost, self._cost_map
        try:
            new, _ = self.sim.step(state, command=command)
        except CommandError as exc:  # checked before, so this is a simulator-side refusal
            raise ActionError(str(exc).replace("command:", "action:", 1)) from None
        self.state = new
        self._observe(new)
        if self.reward == "team":
            return np.full(self.n, before - self.current()[1].cost)
        assert map_before is not None and self._cost_map is not None  # kept for "share"
        return self._shares(map_before - self._cost_map, state.positions, new.positions)

    @property
    def active(self) -> np.ndarray:
        return self.current()[0].status == Status.ACTIVE

    def done(self) -> tuple[bool, bool]:
        """(terminated: J ≤ tolerance, truncated: the mission's duration reached)."""
        state, ev, _ = self.current()
        term = self.tolerance is not None and ev.cost <= self.tolerance
        return bool(term), bool(self.sim.finished(state))

    # ------------------------------------------------------------------ actions
    def command(self, actions: dict[int, Any]) -> np.ndarray:
        """(n, width) velocity (and climb) commands from {agent index: action}; the others'
        rows NaN. Discrete moves are in the plane (an altitude mission's agents hold z)."""
        u = np.full((self.n, 2 if self.actions == "discrete" else self.width), np.nan)
        idx = np.fromiter(actions.keys(), dtype=np.int64, count=len(actions))
        try:  # all at once; a bad action falls back to one at a time, which names it
            a = np.array(list(actions.values()))
        except ValueError:
            a = None
        if a is not None and self.actions == "discrete":
            ok = a.shape == (len(idx),) and np.issubdtype(a.dtype, np.integer)
            if ok and ((a >= 0) & (a < len(MOVES))).all():
                u[idx] = self.speed[idx, None] * MOVES[a]
                return u
        elif (
            a is not None and a.shape == (len(idx), self.width)
            and np.issubdtype(a.dtype, np.number)
        ):  # fmt: skip
            a = a.astype(float)
            if np.isfinite(a).all():
                norm = np.hypot(a[:, 0], a[:, 1])
                s = self.speed[idx]
                scale = np.where(norm > s, s / np.where(norm > 0, norm, 1.0), 1.0)
                u[idx, :2] = a[:, :2] * scale[:, None]  # clipped to the vehicle's speed
                if self.aerial:  # the climb rate, clipped to ±max_climb_rate
                    u[idx, 2] = np.clip(a[:, 2], -self.climb[idx], self.climb[idx])
                return u
        for i, v in actions.items():
            u[i] = self._one(i, v)
        return u

    def _one(self, i: int, action) -> np.ndarray:
        name, s = self.names[i], self.speed[i]
        if self.actions == "discrete":
            a = np.asarray(action)
            if a.shape != () or not np.issubdtype(a.dtype, np.integer) or not 0 <= a < len(MOVES):
                raise ActionError(f"action of {name}: expected a move 0..{len(MOVES) - 1} "
                                  f"(got {action!r})")  # fmt: skip
            return s * MOVES[int(a)]
        what = "(vx, vy, vz)" if self.aerial else "(vx, vy)"
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ActionError(f"action of {name}: expected {what} (got {action!r})") from None
        if a.shape != (self.width,):
            raise ActionError(f"action of {name}: expected shape ({self.width},), "
                              f"got {a.shape} (an action is {what})")  # fmt: skip
        if not np.isfinite(a).all():
            raise ActionError(f"action of {name}: velocity is not finite ({a.tolist()})")
        out = a.copy()
        norm = float(np.hypot(a[0], a[1]))
        if norm > s:  # clipped to the vehicle's speed
            out[:2] = a[:2] * (s / norm)
        if self.aerial:
            out[2] = np.clip(a[2], -self.climb[i], self.climb[i])
        return out

    # ------------------------------------------------------------------ rewards
    def cost_map(self, ev) -> np.ndarray:
        """Per cell: Σ_k w_k f_k(E_k) σ_k ΔA, so that its sum is J."""
        fs, eng = ev.fields, self.sim.engine
        out = np.zeros(self.sim.grid.shape)
        for k, task in enumerate(eng.tasks):
            c = task.penalty.value(fs.error[k])
            if eng.sigma[k] is not None:
                c = c * eng.sigma[k]
            out += task.weight * c
        return out * self.sim.grid.cell_area

    def _shares(self, fall: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """Each agent's share: the fall of J over the cells its footprints reached during the
        step (a disk around where it started, of its support radius plus the distance it
        moved). Where footprints overlap, the cells count for each agent."""
        grid = self.sim.grid
        X, Y = self.sim.engine.mesh()
        out = np.zeros(self.n)
        h = min(grid.dx, grid.dy)
        for i in np.flatnonzero(~np.isnan(before[:, 0])):
            fps = self.sim.groups[self.group[i]].task_footprints("").values()
            p = before[i]
            r = max(fp.resolve(h).support for fp in fps) + float(np.hypot(*(after[i] - p)))
            wi, wj = grid.window(tuple(p), r)
            disk = (X[wi, wj] - p[0]) ** 2 + (Y[wi, wj] - p[1]) ** 2 <= r * r
            out[i] = float(np.sum(fall[wi, wj][disk]))
        return out
