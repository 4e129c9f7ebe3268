"""Vehicle models: how a law's velocity command becomes motion over one step (Eq. 1 and on).

A vehicle model maps the commanded velocity u (what the laws and outside commands give) and
heading rate to the next poses. Every model keeps Q closed: a step that would leave the domain
ends on its edge. ``SingleIntegrator`` is the paper's ṗ = u with an optional speed limit.

A model is a frozen dataclass whose limits are its parameters (:func:`dfswarm.core.params.param`,
declared once for the constructor's check and the ``[agents.vehicle]`` table's schema);
:func:`register_vehicle` lets mission files name it (``model = "..."``). A model must be pure
(new arrays out, its inputs untouched) and keep every agent in Q;
:func:`dfswarm.testing.check_vehicle` checks both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ..core.grid import Grid
from ..core.limits import ACCEL, GAIN, RATE, SPEED
from ..core.params import check_params, param
from ..core.registry import Registry


@runtime_checkable
class Vehicle(Protocol):
    """One step of motion for a set of agents of one group."""

    @property
    def name(self) -> str:
        """The model's name (``single_integrator``, ``unicycle``, ``double_integrator``)."""

    @property
    def max_speed(self) -> float | None:
        """The speed limit (None: unlimited)."""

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

    max_speed: float | None = param(
        None, gt=0, doc="Speed limit (omitted: none) [length/s].", limit=SPEED
    )
    name: ClassVar[str] = "single_integrator"

    def __post_init__(self) -> None:
        check_params(self)

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        """One step of ṗ = u with the speed limit; the step ends on the domain's edge if it would
        leave it. Returns (positions, headings, velocities)."""
        if self.max_speed is None:  # no limit: every scale below is 1, and x·1 = x, bit for bit
            return grid.clip(positions + dt * command), headings + dt * turn, command.copy()
        speed = self.max_speed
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

    max_speed: float = param(gt=0, doc="Largest forward speed [length/s].", limit=SPEED)
    max_turn_rate: float = param(gt=0, doc="Largest turn rate [rad/s].", limit=RATE)
    min_speed: float = param(0.0, ge=0, doc="Least forward speed [length/s].", limit=SPEED)
    heading_gain: float = param(
        2.0, gt=0, doc="ω = clip(heading_gain · wrap(∠u − θ), ±max_turn_rate) [1/s].", limit=GAIN
    )
    name: ClassVar[str] = "unicycle"

    def __post_init__(self) -> None:
        check_params(self)
        if not (0 <= self.min_speed <= self.max_speed):
            raise ValueError(
                f"min_speed must lie in [0, max_speed = {self.max_speed:g}] (got {self.min_speed})"
            )

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        """One step of the unicycle: turn towards ∠u (bounded rate), drive forward with the part
        of u along the heading. Returns (positions, headings, velocities)."""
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

    max_accel: float = param(gt=0, doc="Largest acceleration [length/s²].", limit=ACCEL)
    max_speed: float | None = param(
        None, gt=0, doc="Speed limit (omitted: none) [length/s].", limit=SPEED
    )
    name: ClassVar[str] = "double_integrator"

    def __post_init__(self) -> None:
        check_params(self)

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        """One step of the double integrator: accelerate towards u (at most ``max_accel``), move.
        Returns (positions, headings, velocities)."""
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


VEHICLES: Registry[type] = Registry("vehicle model")


def register_vehicle(cls: type, name: str | None = None, *, replace: bool = False) -> type:
    """Let mission files name the vehicle class ``cls`` (``[agents.vehicle] model = name``,
    by default its ``name``); its parameters are the table's keys. Returns ``cls``."""
    if not callable(getattr(cls, "move", None)):
        raise TypeError(f"register_vehicle: {cls.__name__} has no move() method")
    key = name or getattr(cls, "name", None)
    if not isinstance(key, str):
        raise TypeError(f"register_vehicle: {cls.__name__} needs a name (class attribute or name=)")
    VEHICLES.register(key, cls, replace=replace)
    return cls


for _cls in (SingleIntegrator, Unicycle, DoubleIntegrator):
    register_vehicle(_cls)


def group_vehicle(group: Any) -> Vehicle:
    """An agent group's vehicle model: its own, or the single integrator with its speed limit."""
    v = getattr(group, "vehicle", None)
    return v if v is not None else SingleIntegrator(group.max_speed)


def make_vehicle(model: str, **limits: Any) -> Vehicle:
    """A vehicle model by name from flat limits (the keys of ``[agents.vehicle]``; None: the
    model's default)."""
    return VEHICLES[model](**{k: v for k, v in limits.items() if v is not None})
