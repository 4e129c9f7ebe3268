"""Vehicle models: how a law's velocity command becomes motion over one step (Eq. 1 and on).

A vehicle model maps the commanded velocity u (what the laws and outside commands give) and
heading rate to the next poses. Every model keeps Q closed: a step that would leave the domain
ends on its edge. ``SingleIntegrator`` is the paper's ṗ = u with an optional speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.grid import Grid


@runtime_checkable
class Vehicle(Protocol):
    """One step of motion for a set of agents of one group."""

    name: str
    max_speed: float | None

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
    name: str = "single_integrator"

    def __post_init__(self) -> None:
        if self.max_speed is not None and not (self.max_speed > 0 and np.isfinite(self.max_speed)):
            raise ValueError(f"max_speed must be > 0 (got {self.max_speed})")

    def move(self, grid, positions, headings, velocities, command, turn, dt):
        speed = np.inf if self.max_speed is None else self.max_speed
        norm = np.hypot(command[:, 0], command[:, 1])
        scale = np.where(norm > speed, speed / np.where(norm > 0, norm, 1.0), 1.0)
        # (dt·u)·scale, in this order: the arithmetic of the earlier releases, bit for bit
        new = grid.clip(positions + dt * command * scale[:, None])
        return new, headings + dt * turn, command * scale[:, None]
