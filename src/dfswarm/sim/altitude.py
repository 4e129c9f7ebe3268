"""Agents that choose their altitude: the vertical channel of the simulator.

A mission whose groups give ``altitudes`` carries z in :class:`SimState.altitudes`. At every
evaluation each altitude-dependent DF (:class:`dfswarm.core.altitude.AltitudeFootprint`) is
bound to the engine as its planar member at the agent's altitude (:func:`planar_slots`), so
D, E, J and every planar integral the laws read take z into account with the compiled
kernels; :func:`altitude_descent` adds −∂J/∂z_i = Σ_k ω_ik Σ_q ∂D_i/∂z · f′(E_k) σ_k ΔA
(analytic ∂D/∂z over the agent's window).

The altitude rule of each law (:func:`climb_rates`): the gradient law descends J in z with its
gain α (Eq. 8 with the z derivative); the potential-field and switching laws keep Eq. 15 in
the plane and descend J in z with the gradient gain (the switching law's ``gradient.alpha``,
the potential law's 1.0, or the group's ``altitude_gain``); the baselines (Lloyd,
assignment, ergodic) and outside commands hold their altitude (a fixed-altitude rule).
:class:`AltitudeLimits` then clip the climb rate and keep z within its bounds at every step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.altitude import AltitudeFootprint, SquareFootprint
from ..core.binding import Slot
from ..core.footprints import DiskFootprint
from ..core.limits import LENGTH, SPEED
from ..core.params import Param, check_params, param, params_of
from .state import BASELINE, GRADIENT, POTENTIAL

if TYPE_CHECKING:
    from ..core.engine import FieldState
    from .scenario import AgentGroup


@dataclass(frozen=True)
class AltitudeLimits:
    """The vertical limits of a group's vehicles (``[agents.vehicle]`` keys of any model)."""

    min_altitude: float = param(
        0.0, ge=0, doc="Lowest altitude above take-off (altitude missions) [length].", limit=LENGTH
    )
    max_altitude: float | None = param(
        None, gt=0, doc="Highest altitude above take-off (omitted: none) [length].", limit=LENGTH
    )
    max_climb_rate: float | None = param(
        None, gt=0, doc="Largest vertical speed, up or down (omitted: none) [length/s].",
        limit=SPEED,
    )  # fmt: skip

    def __post_init__(self) -> None:
        check_params(self)
        hi = self.max_altitude
        if hi is not None and self.min_altitude > hi:
            raise ValueError(
                f"min_altitude ({self.min_altitude:g}) must not exceed max_altitude ({hi:g})"
            )

    def check(self, z: float) -> str | None:
        """Why altitude ``z`` is outside the bounds (None: inside)."""
        hi = math.inf if self.max_altitude is None else self.max_altitude
        if not (self.min_altitude <= z <= hi) or not math.isfinite(z):
            return f"altitude {z:g} is outside [min_altitude, max_altitude] = " \
                   f"[{self.min_altitude:g}, {hi:g}]"  # fmt: skip
        return None

    def step(self, z: np.ndarray, climb: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(z', applied climb rate) after one step: the rate clipped to ±max_climb_rate, z'
        kept within [min_altitude, max_altitude] (the rate shortened to match)."""
        rate = climb if self.max_climb_rate is None else np.clip(
            climb, -self.max_climb_rate, self.max_climb_rate)  # fmt: skip
        hi = np.inf if self.max_altitude is None else self.max_altitude
        new = np.clip(z + dt * rate, self.min_altitude, hi)
        return new, (new - z) / dt

    def rate_bounds(self, z: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) climb rates allowed this step: ±max_climb_rate, narrowed so that
        z + dt·rate stays within [min_altitude, max_altitude] (never past 0)."""
        cr = np.inf if self.max_climb_rate is None else self.max_climb_rate
        hi_z = np.inf if self.max_altitude is None else self.max_altitude
        lo = np.minimum(np.maximum(-cr, (self.min_altitude - z) / dt), 0.0)
        hi = np.maximum(np.minimum(cr, (hi_z - z) / dt), 0.0)
        return lo, hi


ALTITUDE_PARAMS: tuple[Param, ...] = params_of(AltitudeLimits)
ALTITUDE_KEYS = tuple(p.name for p in ALTITUDE_PARAMS)


def planar_slots(slots: Sequence[Slot], altitudes: np.ndarray | None, spacing: float) -> list[Slot]:
    """The slots with every altitude-dependent DF replaced by its member at the agent's
    altitude on a grid of ``spacing`` (the others unchanged)."""
    if altitudes is None:
        return list(slots)
    return [
        Slot(s.agent, s.task, s.footprint.member(float(altitudes[s.agent]), spacing), s.weight)
        if isinstance(s.footprint, AltitudeFootprint)
        else s
        for s in slots
    ]


def altitude_descent(fs: FieldState, slots: Sequence[Slot], altitudes: np.ndarray) -> np.ndarray:
    """(n,) −∂J/∂z_i = Σ ω Σ_q ∂D_i/∂z · W_k over each agent's window (0 for planar DFs):
    compiled for disk and square members (:mod:`dfswarm.core.altitude_kernels`), NumPy
    (:meth:`AltitudeFootprint.dz_from`) for the others."""
    eng = fs.engine
    grid = eng.grid
    out = np.zeros(len(fs.positions))
    # the engine holds these slots bound by planar_slots: each DF's member at its altitude
    bound = eng.slots
    assert len(bound) == len(slots), "altitude_descent: the slots are not the bound ones"
    batch: dict[tuple[int, bool], tuple[list[int], list[list[float]], list[float]]] = {}
    for s, b in zip(slots, bound, strict=True):
        fp = s.footprint
        if not isinstance(fp, AltitudeFootprint) or s.weight == 0.0:
            continue
        z = float(altitudes[s.agent])
        member = b.footprint
        if isinstance(member, DiskFootprint | SquareFootprint):
            size = member.radius if isinstance(member, DiskFootprint) else member.half_side
            row = [member.amplitude, size, member._edge(), member.support,
                   fp.quality(z, fp.ref_altitude)[1], fp._dlog_scale_dz(z)]  # fmt: skip
            agents, rows, weights = batch.setdefault(
                (s.task, isinstance(member, SquareFootprint)), ([], [], []))  # fmt: skip
            agents.append(s.agent)
            rows.append(row)
            weights.append(s.weight)
            continue
        out[s.agent] += s.weight * _window_dz(fs, fp, member, s.agent, z, fs.descent_weight(s.task))
    for (task, square), (agents, rows, weights) in batch.items():
        from ..core.altitude_kernels import dz_sums

        idx = np.asarray(agents, dtype=np.int64)
        acc = np.zeros(len(idx))
        dz_sums(square, np.asarray(rows, dtype=float), np.ascontiguousarray(fs.positions[idx]),
                grid.origin[0], grid.origin[1], grid.dx, grid.dy, fs.descent_weight(task),
                acc)  # fmt: skip
        np.add.at(out, idx, np.asarray(weights) * acc)
    return out


def _window_dz(fs: FieldState, fp: AltitudeFootprint, member, agent: int, z: float, W):
    """Σ ∂D/∂z · W over one agent's window, in NumPy (any altitude-dependent shape)."""
    grid = fs.engine.grid
    X, Y = fs.engine.mesh()
    p = fs.positions[agent]
    sl = grid.window((float(p[0]), float(p[1])), member.support)
    ox, oy = X[sl] - p[0], Y[sl] - p[1]
    v, dx, dy, _ = member.evaluate(ox, oy, float(fs.headings[agent]))
    return float(np.sum(fp.dz_from(member, z, ox, oy, v, dx, dy) * W[sl]))


def altitude_gain(group: AgentGroup, law: Any) -> float:
    """The gain of a group's altitude descent: its ``altitude_gain``, else the law's gradient
    gain α (the switching law's ``gradient.alpha``), else 1."""
    g = getattr(group, "altitude_gain", None)
    if g is not None:
        return float(g)
    if hasattr(law, "alpha"):
        return float(law.alpha)
    inner = getattr(law, "gradient", None)
    return float(getattr(inner, "alpha", 1.0))


def climb_rates(
    descent: np.ndarray, mode: np.ndarray, members: Sequence[np.ndarray], gains: Sequence[float]
) -> np.ndarray:
    """(n,) commanded climb rates: gain · (−∂J/∂z) for agents the gradient, potential-field or
    switching laws drive; 0 (hold altitude) for baselines, outside commands and the inactive."""
    rate = np.zeros(len(descent))
    for ag, gain in zip(members, gains, strict=True):
        if ag.size:
            rate[ag] = gain * descent[ag]
    driven = (mode == GRADIENT) | (mode == POTENTIAL)
    rate[~driven | (mode == BASELINE)] = 0.0
    return rate


def climb_bounds(
    groups: Sequence[AgentGroup], limits: Sequence[AltitudeLimits], state: Any,
    members: Sequence[np.ndarray], dt: float,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(lo, hi) per agent: the climb rates its group's vehicle allows this step
    (:meth:`AltitudeLimits.rate_bounds`; 0 for a planar group's agents and the inactive)."""
    n = state.n_agents
    lo, hi = np.zeros(n), np.zeros(n)
    z = np.asarray(state.altitudes, float)
    for gi, ag in enumerate(members):
        if ag.size and groups[gi].altitudes is not None:
            lo[ag], hi[ag] = limits[gi].rate_bounds(z[ag], dt)
    return lo, hi
