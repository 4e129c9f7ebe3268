"""B missions of one shape stepped together: :class:`BatchSim`.

Every mission is a :class:`dfswarm.Scenario` of the same shape (grid, number of agents, the
law's kind); positions, targets, demand, gains, speed limits, ``dt`` and durations may differ.
One call of :meth:`BatchSim.step` moves every mission by one step and evaluates the new poses
in one compiled pass over the batch (:mod:`.kernel`); each mission's trajectory is the one
:class:`dfswarm.Simulator` gives for it alone (tests/test_batch.py, to 1e-12).

The missions it takes (others are refused with the reason): one agent group with one Gaussian
footprint and the single integrator, the unicycle or the double integrator (each mission
its own model and limits), one task (weight 1, σ = 1, static targets and regions,
any penalty power), the switching, gradient or potential-field law, global knowledge, no
events, random losses or safety filter. The potential field is always the exact direct sum
(the Simulator's ``pf_method="direct"``; ``"auto"`` picks it too for 5 agents on up to 400²
cells and 50 agents on 400², checked; larger missions may get the FFT there, within 1e-2).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

import dfswarm.sim.batch.kernel as K  # the module, not the package: no cycle through __init__

from ...core.fieldpass import tiles_of

if TYPE_CHECKING:
    from ..scenario import Scenario

DEFAULT_RADIUS = 2.0  # the observation's C_i^R radius for laws that have none (envs.observe)


class BatchActionError(ValueError):
    """Actions a batch cannot apply: wrong shape, not finite (names the mission and agent)."""


class BatchMemoryError(MemoryError):
    """A batch that would not fit in memory (refused before anything is allocated)."""


class BatchMissionError(ValueError):
    """A mission the batched core does not step (the reason is in the message)."""


@dataclass(frozen=True)
class Mission:
    """One mission's arrays and gains as the batch keeps them."""

    scenario: Any
    law: int
    gains: np.ndarray  # (N_GAINS,)
    prm: np.ndarray  # Gaussian [a, σ, R, support]
    dstar: np.ndarray  # (nx, ny)
    positions: np.ndarray  # (N, 2)
    headings: np.ndarray  # (N,)
    steps: int
    tolerance: float  # −inf: never terminates


def law_gains(law) -> tuple[int, np.ndarray]:
    """(law code, gains vector) of a switching, gradient or potential-field law."""
    from ..laws import GradientLaw, PotentialLaw, SwitchingLaw

    g = np.zeros(K.N_GAINS)
    if type(law) is SwitchingLaw:
        code, grad, pot = K.LAW_SWITCHING, law.gradient, law.potential
        g[K.G_GAMMA], g[K.G_R], g[K.G_CRUISE] = law.gamma, law.neighborhood, law.cruise_speed
        g[K.G_OBS_R] = law.neighborhood
    elif type(law) is GradientLaw:
        code, grad, pot = K.LAW_GRADIENT, law, PotentialLaw()
        g[K.G_OBS_R] = DEFAULT_RADIUS
    elif type(law) is PotentialLaw:
        code, grad, pot = K.LAW_POTENTIAL, GradientLaw(), law
        g[K.G_OBS_R] = DEFAULT_RADIUS
    else:
        raise BatchMissionError(f"law {getattr(law, 'name', law)!r}: the batched core steps "
                                "the switching, gradient and potential laws")  # fmt: skip
    g[K.G_ALPHA] = grad.alpha
    g[K.G_AHEAD] = grad.alpha if grad.alpha_heading is None else grad.alpha_heading
    g[K.G_BETA], g[K.G_GPF], g[K.G_GD] = pot.beta, pot.gamma_pf, pot.gamma_d
    g[K.G_TURN] = pot.turn_gain
    g[K.G_OBS_GPF], g[K.G_OBS_GD] = pot.gamma_pf, pot.gamma_d
    return code, g


def vehicle_gains(veh, g: np.ndarray, refuse: Callable[[str], Exception]) -> None:
    """Write the vehicle model's code and limits into the gains row ``g`` (or raise
    ``refuse(why)`` for a model the core does not step)."""
    from ..dynamics import DoubleIntegrator, SingleIntegrator, Unicycle

    kind = {SingleIntegrator: K.VEH_SINGLE, Unicycle: K.VEH_UNICYCLE,
            DoubleIntegrator: K.VEH_DOUBLE}.get(type(veh))  # fmt: skip
    if kind is None:
        raise refuse(f"the vehicle {getattr(veh, 'name', veh)!r} (the single integrator, the "
                     "unicycle and the double integrator only)")  # fmt: skip
    g[K.G_VEHICLE] = kind
    g[K.G_SPEED] = math.inf if veh.max_speed is None else veh.max_speed
    if isinstance(veh, Unicycle):
        g[K.G_MIN_SPEED], g[K.G_MAX_TURN] = veh.min_speed, veh.max_turn_rate
        g[K.G_HEADING_GAIN] = veh.heading_gain
    elif isinstance(veh, DoubleIntegrator):
        g[K.G_ACCEL] = veh.max_accel


def prepare(sc: Scenario) -> Mission:
    """A scenario as the batch keeps it, or BatchMissionError saying why it cannot be."""
    from ...core.engine import Engine
    from ...core.footprints import GAUSSIAN, kernel_code
    from ..dynamics import group_vehicle

    name = getattr(sc, "name", "mission")

    def refuse(why: str) -> BatchMissionError:
        return BatchMissionError(f"mission {name!r}: {why} (the batched core does not step it)")

    groups = sc.all_groups()
    if len(groups) != 1:
        raise refuse(f"{len(groups)} agent groups (one only)")
    if sc.events or sc.random_losses is not None:
        raise refuse("events or random losses")
    if sc.communication is not None or getattr(sc, "safety", None) is not None:
        raise refuse("a communication model or a safety filter")
    if len(sc.tasks) != 1:
        raise refuse(f"{len(sc.tasks)} tasks (one only)")
    task, grp = sc.tasks[0], groups[0]
    if task.weight != 1.0 or task.weighting(sc.grid) is not None or not task.is_static:
        raise refuse("a task weight or σ other than 1, or a moving / scheduled demand")
    fps = list(grp.task_footprints(task.name).values())
    h = min(sc.grid.dx, sc.grid.dy)
    if len(fps) != 1 or kernel_code(fps[0].resolve(h)) != GAUSSIAN or grp.weights is not None:
        raise refuse("a footprint other than one Gaussian")
    code, gains = law_gains(sc.laws()[0])
    vehicle_gains(group_vehicle(grp), gains, refuse)
    gains[K.G_DT] = sc.dt
    dstar = Engine(sc.grid, sc.tasks, threads=1).desired(0, 0.0).copy()
    fp = fps[0].resolve(h)
    tol = sc.stop_tolerance
    return Mission(
        scenario=sc,
        law=code,
        gains=gains,
        prm=np.ascontiguousarray(fp.params(h), dtype=float),
        dstar=dstar,
        positions=np.array(sc.initial_positions, dtype=float),
        headings=np.array(sc.initial_headings, dtype=float),
        steps=int(round(sc.duration / sc.dt)),
        tolerance=-math.inf if tol is None else float(tol),
    )


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable; else the physical pages free)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def batch_bytes(batch: int, shape: tuple[int, int], agents: int, patch: int, coarse: tuple,
                neighbours: int, threads: int) -> int:  # fmt: skip
    """Bytes a batch keeps: per mission D*, its coarse map, the agents' state and observations;
    per thread one mission's scratch fields."""
    nx, ny = shape
    cx, cy = coarse
    per = 16 * nx * ny + 8 * (cx + patch) * (cy + patch)  # D*, its need cells (at most all)
    per += agents * (8 * 20 + 8 * 2 * patch * patch + 4 * (2 * patch * patch + 3 * neighbours + 20))
    return int(batch * per + threads * 8 * 8 * nx * ny)


StepOut = tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]


class BatchSim:
    """B missions stepped together. ``missions``: a list of scenarios (B = its length; a
    finished one restarts from its start) or a callable ``(index) -> Scenario`` such as a
    :class:`dfswarm.sim.batch.MissionGenerator` (then ``batch`` = B, and every mission that
    finishes is replaced by a new one). ``patch``, ``coarsen``, ``neighbours``: the
    observation's sizes (those of :class:`dfswarm.envs.ObservationConfig`); ``threads``: cores
    (None: all; results do not depend on it); ``max_bytes``: the memory the batch may take
    (None: what the machine has available now)."""

    def __init__(
        self,
        missions: Sequence[Scenario] | Callable[[int], Scenario],
        batch: int | None = None,
        *,
        patch: int = 9,
        coarsen: int | None = None,
        neighbours: int = 4,
        auto_reset: bool = True,
        threads: int | None = None,
        max_bytes: int | None = None,
    ) -> None:
        from ...core.jit import resolve_threads

        if callable(missions):
            if batch is None or int(batch) < 1:
                raise ValueError(f"batch must be an integer >= 1 with a generator (got {batch})")
            self._draw: Callable[[int], Scenario] | None = missions
            first = [missions(0)]
            self.num = int(batch)
        else:
            first = list(missions)
            if not first:
                raise ValueError("missions: give at least one scenario")
            self._draw = None
            self.num = len(first)
        self.threads = resolve_threads(threads)
        self.auto_reset = auto_reset
        m0 = prepare(first[0])
        sc = m0.scenario
        self.grid = sc.grid
        self.n = len(m0.positions)
        self.law = m0.law
        if not (isinstance(patch, int) and patch >= 1 and patch % 2 == 1):
            raise ValueError(f"patch must be an odd integer >= 1 (got {patch!r})")
        g = self.grid
        h = min(g.dx, g.dy)
        c = coarsen or max(1, round(4.0 * m0.prm[3] / (patch * h)))
        self.patch, self.coarsen, self.neighbours = patch, int(c), int(neighbours)
        self.coarse_shape = (-(-g.nx // c), -(-g.ny // c))
        need = batch_bytes(self.num, g.shape, self.n, patch, self.coarse_shape, neighbours,
                           self.threads)  # fmt: skip
        room = available_memory() if max_bytes is None else int(max_bytes)
        if need > room:
            raise BatchMemoryError(
                f"a batch of {self.num:,} missions ({self.n} agents, {g.nx} × {g.ny} cells) "
                f"needs {need / 2**30:.3g} GiB; {room / 2**30:.3g} GiB are available"
            )
        self._alloc()
        self.missions: list[Mission | None] = [None] * self.num
        self.episodes = np.zeros(self.num, dtype=np.int64)  # episodes started per slot
        self._drawn = 0
        self._pending = first
        self.reset()

    # ------------------------------------------------------------ arrays
    def _alloc(self) -> None:
        B, N, g, k = self.num, self.n, self.grid, self.patch
        cx, cy = self.coarse_shape
        z = np.zeros
        self.dstar = z((B, g.nx, g.ny))
        self.cdes = z((B, cx + k - 1, cy + k - 1))
        self._tiles = tiles_of(g.shape)
        self.need_tiles = z((B, *self._tiles.nt), np.bool_)
        self.need_blocks = z((B, cx, cy), np.bool_)
        self.cells = z((B, 1), np.int64)  # per mission: [count, its need cells (flat)...]
        self.gains = z((B, K.N_GAINS))
        self.prm = z((B, 4))
        self.positions, self.headings, self.velocities = z((B, N, 2)), z((B, N)), z((B, N, 2))
        self.u_law, self.turn_law = z((B, N, 2)), z((B, N))
        self.mode = z((B, N), np.int8)
        self.cost = z(B)
        self.loc, self.pull = z((B, N, 5)), z((B, N, 2))
        self.near = z((B, N), np.bool_)
        f = np.float32
        self.obs_err, self.obs_des = z((B, N, k, k), f), z((B, N, k, k), f)
        self.ovec = z((B, N, 13 + 3 * self.neighbours), f)
        self.status = z(B, np.int64)
        self.step_count = z(B, np.int64)
        self.steps = z(B, np.int64)
        self.tolerance = z(B)
        (x0, y0), (bx, by) = g.origin, g.bounds
        self._grid = np.array([x0, y0, g.dx, g.dy, bx[0], bx[1], by[0], by[1], g.cell_area,
                               0.0, float(self.coarsen)])  # fmt: skip
        self._xs, self._ys = np.ascontiguousarray(g.xs), np.ascontiguousarray(g.ys)
        X, Y = g.mesh()
        self._mesh = np.ascontiguousarray(np.stack([X.ravel(), Y.ravel()]))
        self._no_cmd = z((B, N, 2))
        self._no_has = z((B, N), np.bool_)
        self._all_cmd = np.ones((B, N), np.bool_)

    def _next(self, b: int) -> Scenario:
        if self._pending:
            return self._pending.pop(0)
        if self._draw is not None:
            self._drawn += 1
            return self._draw(self._drawn)
        m = self.missions[b]
        assert m is not None
        return m.scenario  # a list: a finished mission starts again

    def _load(self, b: int, sc: Scenario) -> None:
        m = prepare(sc)
        g = self.grid
        if m.scenario.grid != g or len(m.positions) != self.n or m.law != self.law:
            raise BatchMissionError(
                f"mission {b} ({getattr(sc, 'name', '')!r}): not of the batch's shape (grid "
                f"{g.nx} × {g.ny}, {self.n} agents, the same law)"
            )
        power = sc.tasks[0].penalty.power
        if self._grid[9] == 0.0:
            self._grid[9] = power
        elif power != self._grid[9]:
            raise BatchMissionError(f"mission {b}: penalty power {power} (the batch's is "
                                    f"{self._grid[9]})")  # fmt: skip
        self.missions[b] = m
        self.dstar[b], self.gains[b], self.prm[b] = m.dstar, m.gains, m.prm
        cx, cy = self.coarse_shape
        self.cdes[b] = K.coarse_desired(m.dstar, self.coarsen, cx, cy, self.patch // 2)
        self.need_tiles[b], self.need_blocks[b] = K.demand_tiles(m.dstar, self.coarsen, cx, cy,
                                                                 *self._tiles.nt)  # fmt: skip
        need = np.flatnonzero(m.dstar > 0.0)  # the engine's need cells, in its order
        if len(need) + 1 > self.cells.shape[1]:  # room for the largest so far
            grown = np.zeros((self.num, len(need) + 1), np.int64)
            grown[:, : self.cells.shape[1]] = self.cells
            self.cells = grown
        self.cells[b, 0] = len(need)
        self.cells[b, 1 : 1 + len(need)] = need
        self.positions[b], self.headings[b] = m.positions, m.headings
        self.velocities[b] = 0.0
        self.step_count[b], self.steps[b], self.tolerance[b] = 0, m.steps, m.tolerance
        self.episodes[b] += 1

    def _run(self, which: np.ndarray, move: bool, cmd=None, has=None) -> None:
        from ...core.jit import use_threads

        use_threads(self.threads)
        cmd = self._no_cmd if cmd is None else cmd
        has = self._no_has if has is None else has
        K.step_batch(which, self.law, self.gains, self.prm, self.dstar, self.cdes, self._xs,
                     self._ys, self._grid, self.positions, self.headings, self.velocities, cmd,
                     has, move, self.u_law, self.turn_law, self.mode, self.cost, self.loc,
                     self.pull, self.near, self.obs_err, self.obs_des, self.ovec, self.status,
                     self.need_tiles, self.need_blocks, self.cells, self._mesh,
                     4 * self.threads)  # fmt: skip
        bad = which[self.status[which] != K.OK]
        if bad.size:
            b = int(bad[0])
            what = {K.BAD_COMMAND: "the velocity command", K.BAD_POSITION: "a position",
                    K.BAD_COST: "the cost J"}[int(self.status[b])]  # fmt: skip
            from ..simulator import SimulationError

            raise SimulationError(int(self.step_count[b]), float(self.step_count[b] *
                                  self.gains[b, K.G_DT]), what, f"(mission {b})")  # fmt: skip

    # ------------------------------------------------------------ episodes
    def reset(self, which: Sequence[int] | np.ndarray | None = None) -> None:
        """Start new episodes in the missions ``which`` (None: all)."""
        idx = np.arange(self.num) if which is None else np.asarray(which, dtype=np.int64)
        for b in idx:
            self._load(int(b), self._next(int(b)))
        self._run(idx.astype(np.int64), False)

    def check_actions(self, actions) -> np.ndarray:
        """``actions`` as a (B, N, 2) float array, or BatchActionError naming the first bad
        mission and agent."""
        try:
            a = np.asarray(actions, dtype=float)
        except (TypeError, ValueError):
            raise BatchActionError(f"actions: expected a ({self.num}, {self.n}, 2) array of "
                                   "velocities") from None  # fmt: skip
        if a.shape != (self.num, self.n, 2):
            raise BatchActionError(f"actions: expected shape ({self.num}, {self.n}, 2) "
                                   f"(missions, agents, velocity), got {a.shape}")  # fmt: skip
        bad = ~np.isfinite(a).all(axis=2)
        if bad.any():
            b, i = (int(v) for v in np.argwhere(bad)[0])
            raise BatchActionError(f"action of mission {b}, agent {i}: velocity is not finite "
                                   f"({a[b, i].tolist()})")  # fmt: skip
        return a

    def step(self, actions=None, *, checked: bool = False) -> StepOut:
        """One step of every mission: ``actions`` (B, N, 2) velocities (None: the laws').
        Returns (reward −ΔJ, terminated J ≤ tolerance, truncated duration reached, info).
        With ``auto_reset``, finished missions start a new episode at once; ``info`` then has
        ``"done"`` (their indices) and ``"final_cost"``, ``"final_positions"`` of them, and
        ``"final_obs"`` their last observations (see :meth:`observe`). ``checked``: the
        actions are already a finite (B, N, 2) float array (:meth:`check_actions`)."""
        before = self.cost.copy()
        which = np.arange(self.num, dtype=np.int64)
        if actions is None:
            self._run(which, True)
        else:
            a = actions if checked else self.check_actions(actions)
            self._run(which, True, np.ascontiguousarray(a, dtype=float), self._all_cmd)
        self.step_count += 1
        reward = before - self.cost
        terminated = self.cost <= self.tolerance
        truncated = self.step_count >= self.steps
        info: dict[str, Any] = {}
        done = np.flatnonzero(terminated | truncated)
        if self.auto_reset and done.size:
            info["done"] = done
            info["final_cost"] = self.cost[done].copy()
            info["final_positions"] = self.positions[done].copy()
            info["final_obs"] = {k: v[done] for k, v in self.observe().items()}
            self.reset(done)
        return reward, terminated, truncated, info

    # ------------------------------------------------------------ observations
    def observe(self) -> dict[str, np.ndarray]:
        """Every mission's observations (float32, leading axes (B, N)), the keys and meaning of
        :mod:`dfswarm.envs.observe` plus ``active`` (every agent of a batch is)."""
        v, m = self.ovec, self.neighbours
        B, n = self.num, self.n
        out = {k: v[..., a:b].copy() for k, (a, b) in K.OBS_COLUMNS.items()}
        out["error"] = self.obs_err.copy()
        out["desired"] = self.obs_des.copy()
        out["neighbours"] = v[..., 13 + m :].reshape(B, n, m, 2).copy()
        out["neighbour_mask"] = v[..., 13 : 13 + m].copy()
        out["active"] = np.ones((B, n), np.float32)
        return out
