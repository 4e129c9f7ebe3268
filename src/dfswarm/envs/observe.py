"""What each agent observes: local patches of the error and of D*, its own motion, its
neighbours, and the integrals its onboard computation gives (what the paper's laws read).

Every array has one row per agent of the mission (event-added ones included); rows of agents
that are not active are zero. One observation, per agent ``i``:

* ``position`` (2,): p_i; ``velocity`` (2,): the velocity it moved with in the last step;
  ``heading`` (2,): (cos θ_i, sin θ_i);
* ``error`` (k, k): max(0, E) averaged over blocks of ``coarsen`` × ``coarsen`` cells, on the
  k × k blocks around the agent's block (summed over the tasks it serves; zero outside Q);
  ``desired`` (k, k): D* on the same blocks;
* ``neighbours`` (m, 2): p_j − p_i of the m nearest active agents within ``comm_range``,
  nearest first, zero-padded; ``neighbour_mask`` (m,): 1 where a row is a neighbour;
* ``descent`` (2,): −∂J/∂p_i = ∫ ∂D_i/∂p_i f′(E) σ dq (the gradient of Eq. 8, α = 1);
  ``coverage`` (2,): (C_i^R, ∫ D_i dq) of Eq. 16, R = the law's neighbourhood;
  ``pull`` (2,): the potential-field integral of Eq. 15 (β = 1, the law's γ_PF and γ_D);
  ``demand_near`` (1,): 1 where D* > 0 at some cell within R/2 of the agent (the switching
  law's cruise-speed rule reads it), else 0.

In a mission with altitudes (:mod:`dfswarm.sim.altitude`) every agent also observes

* ``altitude`` (1,): z_i above take-off; ``altitude_range`` (2,): its vehicle's
  (min_altitude, max_altitude) (a missing max: :data:`UNBOUNDED`), so a policy can normalise
  z itself; ``descent_z`` (1,): −∂J/∂z_i, the altitude descent the laws climb by (α = 1).

(rows of agents whose group flies at no altitude are zero). Planar missions have none of them.

The last three are what an agent computes from its own sensor over its footprint (the first
two) and from a map of the far error (the pull): the potential field needs the error far from
the agent, which no local patch carries, so it is given as a vector. With them a policy can
rebuild the switching law exactly (:func:`dfswarm.envs.expert_policy`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..sim.laws import PotentialLaw, SwitchingLaw
from ..sim.laws.switching import demand_near

VECTOR_KEYS = ("position", "velocity", "heading", "descent", "coverage", "pull")
ALTITUDE_KEYS = ("altitude", "altitude_range", "descent_z")  # altitude missions only
# the field integrals have no useful bound; Gymnasium's checker asks for finite ones
UNBOUNDED = 1e9
DEFAULT_RADIUS = 2.0  # C_i^R radius for laws that have none (SwitchingLaw's default)


@dataclass(frozen=True)
class ObservationConfig:
    """Sizes of the observation. ``coarsen`` None: blocks sized so that the patch spans twice
    the widest footprint's diameter; ``comm_range`` None: every agent is in range."""

    patch: int = 9
    coarsen: int | None = None
    neighbours: int = 4
    comm_range: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.patch, int) and self.patch >= 1 and self.patch % 2 == 1):
            raise ValueError(f"patch must be an odd integer >= 1 (got {self.patch!r})")
        if self.coarsen is not None and not (isinstance(self.coarsen, int) and self.coarsen >= 1):
            raise ValueError(f"coarsen must be an integer >= 1 (got {self.coarsen!r})")
        if not (isinstance(self.neighbours, int) and self.neighbours >= 0):
            raise ValueError(f"neighbours must be an integer >= 0 (got {self.neighbours!r})")
        r = self.comm_range
        if r is not None and not (r > 0 and not math.isnan(r)):
            raise ValueError(f"comm_range must be > 0 (got {r!r})")


def sensing_gains(law) -> tuple[float, float, float]:
    """(R, γ_PF, γ_D) an agent driven by ``law`` senses with (other laws than the paper's:
    the switching law's defaults)."""
    if isinstance(law, SwitchingLaw):
        return law.neighborhood, law.potential.gamma_pf, law.potential.gamma_d
    pot = law if isinstance(law, PotentialLaw) else PotentialLaw()
    return DEFAULT_RADIUS, pot.gamma_pf, pot.gamma_d


class Observer:
    """Builds every agent's observation from a simulator's evaluation of a state."""

    def __init__(self, sim, config: ObservationConfig) -> None:
        self.sim = sim
        self.config = config
        g = sim.grid
        c = config.coarsen
        if c is None:
            fps = [fp for grp in sim.groups for fp in grp.task_footprints("").values()]
            support = max(fp.resolve(min(g.dx, g.dy)).support for fp in fps)
            c = max(1, round(4.0 * support / (config.patch * min(g.dx, g.dy))))
        self.coarsen = c
        self.coarse_shape = (-(-g.nx // c), -(-g.ny // c))
        self.block = (c * g.dx, c * g.dy)  # size of one coarse block
        self.gains = [sensing_gains(lw) for lw in sim.laws]
        self.timings: dict[str, list] | None = None  # a dict: seconds per part, per call

    # -------------------------------------------------------------- maps
    def _coarse(self, field: np.ndarray) -> np.ndarray:
        """Block means of a grid field, padded with one patch half-width of zeros around."""
        c, (cx, cy), h = self.coarsen, self.coarse_shape, self.config.patch // 2
        nx, ny = field.shape
        buf = np.zeros((cx * c, cy * c))
        buf[:nx, :ny] = field
        blocks = buf.reshape(cx, c, cy, c).mean(axis=(1, 3))
        return np.pad(blocks, h)

    def _patches(self, maps: list[np.ndarray], weights: np.ndarray, cells) -> np.ndarray:
        """(n, k, k): Σ_t weights[:, t] × the patch of maps[t] at each agent's block."""
        k = self.config.patch
        out = np.zeros((len(weights), k, k))
        ix, iy = cells
        for t, m in enumerate(maps):
            w = weights[:, t]
            if not w.any():
                continue
            win = sliding_window_view(m, (k, k))
            out += w[:, None, None] * win[ix, iy]
        return out

    # -------------------------------------------------------------- the observation
    def observe(self, state, ev) -> dict[str, np.ndarray]:
        """Every agent's observation (float64 arrays, one row per agent)."""
        sim, fs = self.sim, ev.fields
        n = state.n_agents
        act = state.active
        pos = np.where(np.isnan(state.positions), 0.0, state.positions)
        obs = {key: np.zeros((n, 2)) for key in VECTOR_KEYS}
        obs["demand_near"] = np.zeros((n, 1))
        obs["position"][act] = pos[act]
        obs["velocity"][act] = state.velocities[act]
        obs["heading"][act] = np.stack([np.cos(state.headings), np.sin(state.headings)], 1)[act]
        clock = self._clock()
        # patches
        g = sim.grid
        cx, cy = self.coarse_shape
        ix = np.clip(((pos[:, 0] - g.bounds[0][0]) // self.block[0]).astype(int), 0, cx - 1)
        iy = np.clip(((pos[:, 1] - g.bounds[1][0]) // self.block[1]).astype(int), 0, cy - 1)
        serve = ev.membership.astype(float)
        errs = [self._coarse(np.maximum(e, 0.0)) for e in fs.error]
        obs["error"] = self._patches(errs, serve, (ix, iy))
        obs["desired"] = self._patches([self._coarse(d) for d in fs.desired], serve, (ix, iy))
        clock("patches")
        obs["neighbours"], obs["neighbour_mask"] = self._neighbours(pos, act)
        clock("neighbours")
        # what the agent computes over its footprint, and the far-field pull
        for gi, members in enumerate(sim.members(state)):
            if members.size == 0:
                continue
            radius, gpf, gd = self.gains[gi]
            loc = fs.local(members, radius)
            obs["descent"][members] = loc.descent
            obs["coverage"][members] = np.stack([loc.contribution, loc.capacity], 1)
            clock("descent, C_i^R")
            obs["pull"][members] = fs.potential(members, gpf, gd)
            clock("pull (Eq. 15)")
            obs["demand_near"][members, 0] = demand_near(fs, pos[members], radius / 2)
        if state.altitudes is not None:
            self._altitude(obs, state, ev)
        return obs

    def _altitude(self, obs: dict[str, np.ndarray], state, ev) -> None:
        """The altitude observations (altitude missions): z, its bounds and −∂J/∂z."""
        n = state.n_agents
        obs["altitude"], obs["descent_z"] = np.zeros((n, 1)), np.zeros((n, 1))
        obs["altitude_range"] = np.zeros((n, 2))
        z = state.altitudes
        ok = state.active & np.isfinite(z)
        obs["altitude"][ok, 0] = z[ok]
        if ev.descent_z is not None:
            obs["descent_z"][ok, 0] = ev.descent_z[ok]
        for i in np.flatnonzero(ok):
            lim = self.sim.altitude_limits[state.group[i]]
            hi = UNBOUNDED if lim.max_altitude is None else lim.max_altitude
            obs["altitude_range"][i] = (lim.min_altitude, hi)

    def _clock(self):
        """A function that appends the time since its last call to ``timings[part]``."""
        timings = self.timings
        if timings is None:
            return lambda part: None
        last = [time.perf_counter()]

        def lap(part: str) -> None:
            now = time.perf_counter()
            timings.setdefault(part, []).append(now - last[0])
            last[0] = now

        return lap

    def _neighbours(self, pos: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, n = self.config.neighbours, len(pos)
        rel = np.zeros((n, m, 2))
        mask = np.zeros((n, m))
        if m == 0:
            return rel, mask
        diff = pos[None, :, :] - pos[:, None, :]  # [i, j] = p_j − p_i
        d = np.hypot(diff[..., 0], diff[..., 1])
        ok = act[:, None] & act[None, :] & ~np.eye(n, dtype=bool)
        if self.config.comm_range is not None:
            ok &= d <= self.config.comm_range
        d = np.where(ok, d, np.inf)
        take = min(m, n)
        order = np.argsort(d, axis=1, kind="stable")[:, :take]
        rows = np.arange(n)[:, None]
        found = np.isfinite(d[rows, order])
        rel[:, :take] = np.where(found[..., None], diff[rows, order], 0.0)
        mask[:, :take] = found
        return rel, mask
