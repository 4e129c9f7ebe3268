"""Thousands of missions as one Gymnasium ``VectorEnv``: :class:`VectorSwarmEnv`, on the
batched core (:class:`dfswarm.sim.batch.BatchSim`).

Each copy is what :class:`dfswarm.envs.SwarmEnv` is for one mission — the same observation
(a Dict of the team's arrays), action ((N, 2) velocities, clipped to the vehicle's speed),
reward (−ΔJ) and ends (terminated: J ≤ tolerance; truncated: the duration reached) — with a
leading batch axis. Finished copies start the next generated mission in the same step
(Gymnasium's ``AutoresetMode.SAME_STEP``: the last observation of the finished episode is in
``infos["final_obs"]``, its info in ``infos["final_info"]``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..sim.batch import BatchActionError, BatchSim, MissionGenerator
from ..sim.batch.kernel import G_DT
from .driver import ActionError, MissionDriver, resolve_scenario
from .observe import ObservationConfig
from .spaces import DTYPE, team_action_space, team_observation_space


def require_torch():
    """torch, or an ImportError naming what to install."""
    try:
        import torch
    except ImportError:
        raise ImportError("as_torch=True needs PyTorch (not a dfswarm dependency): "
                          "pip install torch") from None  # fmt: skip
    return torch


def template(scenario, spacing=None, dt=None, duration=None):
    """The scenario with the grid spacing, dt and duration overrides applied."""
    sc = resolve_scenario(scenario, spacing)
    over = {k: float(v) for k, v in (("dt", dt), ("duration", duration)) if v is not None}
    return dataclasses.replace(sc, **over) if over else sc


class BatchedMissions:
    """What both batched environments share: the generator, the batch, the single mission's
    spaces and the action rule of :class:`MissionDriver` (check, then clip to the speed)."""

    def __init__(self, scenario, num_envs: int, *, generator: bool | dict = True, seed: int = 0,
                 spacing=None, dt=None, duration=None, tolerance=None, speed_limit=None,
                 patch: int = 9, coarsen=None, neighbours: int = 4, threads=None,
                 auto_reset: bool = True, max_bytes=None) -> None:  # fmt: skip
        gen: MissionGenerator | None
        if isinstance(scenario, MissionGenerator):
            gen = scenario
            sc = gen.template
        else:
            sc = template(scenario, spacing, dt, duration)
            opts = generator if isinstance(generator, dict) else {}
            gen = MissionGenerator(sc, seed=seed, **opts) if generator is not False else None
        if tolerance is not None:
            sc = dataclasses.replace(sc, stop_tolerance=float(tolerance))
            if gen is not None:
                gen = dataclasses.replace(gen, template=sc)
        cfg = ObservationConfig(patch, coarsen, neighbours)
        self.driver = MissionDriver(sc, observation=cfg, speed_limit=speed_limit)
        self.generator = gen
        self.num_envs = int(num_envs)
        self._opts = {"patch": patch, "coarsen": self.driver.observer.coarsen,
                      "neighbours": neighbours, "threads": threads, "auto_reset": auto_reset,
                      "max_bytes": max_bytes}  # fmt: skip
        self.batch = self._make(gen, sc)
        self.speed = self.driver.speed  # (N,) the action space's bound per agent

    def _make(self, gen, sc) -> BatchSim:
        if gen is None:
            return BatchSim([sc] * self.num_envs, **self._opts)
        return BatchSim(gen, self.num_envs, **self._opts)

    def reseed(self, seed: int | None) -> None:
        """A new batch (from mission 0 of the generator seeded ``seed``; None: keep the seed)."""
        if seed is not None and self.generator is not None:
            self.generator = dataclasses.replace(self.generator, seed=int(seed))
        self.batch = self._make(self.generator, self.driver.scenario)

    def commands(self, actions) -> np.ndarray:
        """(B, N, 2) velocities from actions in the space (names the first bad mission and
        agent), clipped to each vehicle's speed as :class:`SwarmEnv` clips them."""
        try:
            a = self.batch.check_actions(actions)
        except BatchActionError as exc:
            raise ActionError(str(exc)) from None
        s = self.speed
        over = np.abs(a) > (s * (1 + 1e-6))[None, :, None]
        if over.any():
            b, i, _ = (int(v) for v in np.argwhere(over)[0])
            raise ActionError(f"action of mission {b}, agent {i}: {a[b, i].tolist()} is outside "
                              f"the action space [-{s[i]:g}, {s[i]:g}]²")  # fmt: skip
        norm = np.hypot(a[..., 0], a[..., 1])
        scale = np.where(norm > s, s / np.where(norm > 0, norm, 1.0), 1.0)
        return a * scale[..., None]

    def infos(self) -> dict[str, np.ndarray]:
        b = self.batch
        return {"cost": b.cost.copy(), "time": b.step_count * b.gains[:, G_DT]}


class VectorSwarmEnv(VectorEnv):
    """``num_envs`` missions stepped together (Gymnasium's ``VectorEnv``).

    ``scenario``: a bundled name, a path, a :class:`dfswarm.Scenario` or a
    :class:`dfswarm.sim.batch.MissionGenerator`; by default every copy is a mission drawn from
    it (random starts and targets, seeded by ``seed``; ``generator`` = a dict of
    :class:`MissionGenerator` options, or False for ``num_envs`` copies of the scenario
    itself). ``spacing``, ``dt``, ``duration``, ``tolerance``, ``speed_limit``, ``patch``,
    ``coarsen``, ``neighbours``: as for :class:`dfswarm.envs.SwarmEnv`. ``as_torch``: the
    arrays returned are PyTorch tensors sharing their memory (torch must be installed).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, scenario: Any = "fig4a", num_envs: int = 16, *, as_torch: bool = False,
                 **options: Any) -> None:  # fmt: skip
        self._torch = require_torch() if as_torch else None
        self.missions = BatchedMissions(scenario, num_envs, **options)
        self.num_envs = self.missions.num_envs
        d = self.missions.driver
        self.single_observation_space = team_observation_space(d)
        self.single_action_space = team_action_space(d)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._started = False

    def _out(self, x):
        if self._torch is None:
            return x
        if isinstance(x, dict):
            return {k: self._out(v) for k, v in x.items()}
        return self._torch.from_numpy(np.ascontiguousarray(x))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New missions in every copy: with ``seed``, the first ones of the generator seeded
        so; without, its next ones (never the same mission twice)."""
        super().reset(seed=seed)
        if seed is not None:
            self.missions.reseed(seed)  # missions 0, 1, ... of the generator seeded `seed`
        elif self._started:
            self.missions.batch.reset()  # the generator's next missions
        self._started = True
        return self._out(self.missions.batch.observe()), self._out(self.missions.infos())

    def step(self, actions):
        """One step of every copy: ``actions`` (num_envs, N, 2) velocities."""
        if not self._started:
            raise RuntimeError("step() before reset()")
        if self._torch is not None and isinstance(actions, self._torch.Tensor):
            actions = actions.detach().cpu().numpy()
        u = self.missions.commands(actions)
        batch = self.missions.batch
        reward, term, trunc, extra = batch.step(u, checked=True)
        infos: dict[str, Any] = self.missions.infos()
        if "done" in extra:
            done = extra["done"]
            final = np.full(self.num_envs, None, dtype=object)
            fin = np.full(self.num_envs, None, dtype=object)
            for r, b in enumerate(done):
                final[b] = {k: v[r] for k, v in extra["final_obs"].items()}
                fin[b] = {"cost": float(extra["final_cost"][r])}
            infos["final_obs"], infos["final_info"] = final, fin
            mask = np.zeros(self.num_envs, bool)
            mask[done] = True
            infos["_final_obs"] = infos["_final_info"] = mask
        obs = batch.observe()
        return (self._out(obs), self._out(reward.astype(DTYPE)), self._out(term),
                self._out(trunc), infos)  # fmt: skip
