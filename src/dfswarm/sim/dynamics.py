"""Vehicle models: how a law's velocity command becomes motion over one step (Eq. 1 and on).

A vehicle model maps the commanded velocity u (what the laws and outside commands give) and
heading rate to the next poses. Every model keeps Q closed: a step that would leave the domain
ends on its edge. ``SingleIntegrator`` is the paper's ṗ = u with an optional speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from ..core.grid import Grid


@runtime_checkable
class Vehicle(Protocol):
    """One step of motion for a set of agents of one group."""

    @property
    def name(self) -> str: ...

    @property
    def max_speed(self) -> float | None: ...

    def move(
        self,
        grid: Grid,
        positions: np.ndarray,
        headings: np.ndarray,
        velocities: np.ndarray,
        command: np.ndarray,
        turn: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions, headings, velocities) after one step of ``dt`` s."""
        ...


@dataclass(frozen=True)
class SingleIntegrator:
    """ṗ = u (Eq. 1), |u| clipped to ``max_speed``; θ̇ = the law's heading rate."""

    max_speed: float | None = None
    name: ClassVar[str] = "single_integrator"

    def __post_init__(self) -> None:
        if self.max_speed is not None and not (self.max_speed > 0 and np.isfinite(self.max_speed)):
            raise ValueError(f"max_speed must be > 0 (got {self.max_speed})")

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        speed = np.inf if self.max_speed is None else self.max_speed
        norm = np.hypot(command[:, 0], command[:, 1])
        # speed / norm only where it is used: a tiny (subnormal) norm must not overflow
        scale = np.divide(speed, norm, out=np.ones_like(norm), where=norm > speed)
        # (dt·u)·scale, in this order: the arithmetic of the earlier releases, bit for bit
        new = grid.clip(positions + dt * command * scale[:, None])
        return new, headings + dt * turn, command * scale[:, None]


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles in (−π, π]."""
    return np.angle(np.exp(1j * a))


@dataclass(frozen=True)
class Unicycle:
    """A vehicle that drives forward along its heading and turns at a bounded rate:
    ṗ = v (cos θ, sin θ), θ̇ = ω, with v ∈ [min_speed, max_speed] and |ω| ≤ max_turn_rate.

    The law's velocity command u becomes (v, ω) by heading tracking:
    ω = clip(heading_gain · wrap(∠u − θ), ±max_turn_rate) and
    v = clip(u · (cos θ, sin θ), min_speed, max_speed), the part of u along the heading
    (a vehicle facing away from u slows to min_speed while it turns). Where |u| is below
    1e-9 the vehicle holds its heading. The heading is the vehicle's: an oriented footprint
    turns with it, and the law's own heading rate is not used. One step (explicit Euler):
    p' = p + dt v (cos θ, sin θ), θ' = θ + dt ω, so every recorded step obeys the limits
    exactly (a step that would leave Q ends on its edge, shorter).
    """

    max_speed: float
    max_turn_rate: float
    min_speed: float = 0.0
    heading_gain: float = 2.0
    name: ClassVar[str] = "unicycle"

    def __post_init__(self) -> None:
        for key in ("max_speed", "max_turn_rate", "heading_gain"):
            v = getattr(self, key)
            if not (v > 0 and np.isfinite(v)):
                raise ValueError(f"{key} must be > 0 (got {v})")
        if not (0 <= self.min_speed <= self.max_speed):
            raise ValueError(
                f"min_speed must lie in [0, max_speed = {self.max_speed:g}] (got {self.min_speed})"
            )

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        c, s = np.cos(headings), np.sin(headings)
        norm = np.hypot(command[:, 0], command[:, 1])
        err = _wrap(np.arctan2(command[:, 1], command[:, 0]) - headings)
        w = np.where(norm > 1e-9, self.heading_gain * err, 0.0)
        w = np.clip(w, -self.max_turn_rate, self.max_turn_rate)
        v = np.clip(command[:, 0] * c + command[:, 1] * s, self.min_speed, self.max_speed)
        vel = np.stack([v * c, v * s], axis=1)
        return grid.clip(positions + dt * vel), headings + dt * w, vel


@dataclass(frozen=True)
class DoubleIntegrator:
    """A point mass with bounded acceleration: p̈ = a, |a| ≤ max_accel, |ṗ| ≤ max_speed
    (if given). The law's command is the desired velocity; the vehicle accelerates towards
    it as hard as allowed: a = clip((u − v)/dt, max_accel), v' = v + dt a (then clipped to
    max_speed), p' = p + dt v' (semi-implicit Euler). ``SimState.velocities`` is v. The
    heading follows the law's heading rate, as for the single integrator."""

    max_accel: float
    max_speed: float | None = None
    name: ClassVar[str] = "double_integrator"

    def __post_init__(self) -> None:
        if not (self.max_accel > 0 and np.isfinite(self.max_accel)):
            raise ValueError(f"max_accel must be > 0 (got {self.max_accel})")
        if self.max_speed is not None and not (self.max_speed > 0 and np.isfinite(self.max_speed)):
            raise ValueError(f"max_speed must be > 0 (got {self.max_speed})")

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        dv = command - velocities
        need = np.hypot(dv[:, 0], dv[:, 1])
        room = self.max_accel * dt
        dv *= np.where(need > room, room / np.where(need > 0, need, 1.0), 1.0)[:, None]
        vel = velocities + dv
        if self.max_speed is not None:
            sp = np.hypot(vel[:, 0], vel[:, 1])
            over = sp > self.max_speed
            vel[over] *= (self.max_speed / sp[over])[:, None]
        new = grid.clip(positions + dt * vel)
        # a step cut short by the domain's edge also stops the motion across it
        vel = np.where(new != positions + dt * vel, 0.0, vel)
        return new, headings + dt * turn, vel


VEHICLES = ("single_integrator", "unicycle", "double_integrator")


def make_vehicle(model: str, **limits: float | None) -> Vehicle:
    """A vehicle model by name from flat limits (the keys of ``[agents.vehicle]``)."""
    kw = {k: v for k, v in limits.items() if v is not None}
    if model == "single_integrator":
        return SingleIntegrator(**kw)
    if model == "unicycle":
        return Unicycle(**kw)
    if model == "double_integrator":
        return DoubleIntegrator(**kw)
    raise ValueError(f"unknown vehicle model {model!r} (choose one of {', '.join(VEHICLES)})")
