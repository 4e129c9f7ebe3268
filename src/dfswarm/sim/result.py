"""A run's record, :class:`Result`: plain NumPy arrays, with ``save``, ``summary`` and ``plot``
that delegate to the output layer (imported when called: the only place where the simulation
layer reaches up, declared in tests/test_layers.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .state import STATUS_NAMES

if TYPE_CHECKING:
    from .laws import Law
    from .scenario import AgentGroup, Scenario


@dataclass(eq=False)
class Result:
    """A simulation's record, as plain NumPy arrays (T samples, N agents, M tasks)."""

    scenario: Scenario
    law: str
    time: np.ndarray  # (T,) s
    positions: np.ndarray  # (T, N, 2); NaN before an agent joins, last position once lost
    headings: np.ndarray  # (T, N) rad
    cost: np.ndarray  # (T,) mission cost J = Σ w_k J_k
    task_cost: np.ndarray  # (T, M)
    mode: np.ndarray  # (T, N) int8: 0 gradient, 1 potential, −1 not active
    status: np.ndarray  # (T, N) int8: 0 pending, 1 active, 2 lost
    membership: np.ndarray  # (T, N, M) bool: agent serves task at that time
    target_positions: np.ndarray  # (T, W, 2) every target of every task; NaN when absent
    target_task: np.ndarray  # (W,) task index of each target
    final_desired: list[np.ndarray] = field(default_factory=list)  # per task (nx, ny)
    final_error: list[np.ndarray] = field(default_factory=list)
    wall_time_s: float = 0.0
    stopped_early: bool = False
    laws: list[Law] = field(default_factory=list)  # the law each group ran (all_groups order)
    # the groups that ran: all_groups(), then any added while running (Simulator.add_agents)
    groups: list[AgentGroup] = field(default_factory=list)
    dt: float = 0.0  # the step and duration that actually ran (they may override the scenario's)
    duration: float = 0.0
    record_every: int = 1
    pf_methods: dict[str, int] = field(default_factory=dict)
    # what plug-ins recorded (safety, communication, ...): name -> arrays or numbers
    extra: dict[str, Any] = field(default_factory=dict)
    # (T, N) altitudes above take-off (NaN before an agent joins); None: a planar mission
    altitudes: np.ndarray | None = None

    @property
    def steps(self) -> int:
        """Integration steps that ran (samples are recorded every ``record_every`` steps)."""
        return int(round(self.time[-1] / self.dt)) if self.dt > 0 else len(self.time) - 1

    @property
    def task_names(self) -> list[str]:
        """The tasks' names, in order."""
        return self.scenario.task_names

    @property
    def final_status(self) -> list[str]:
        """Each agent's status at the end (``"active"`` or ``"lost"``), in file order."""
        return [STATUS_NAMES[int(s)] for s in self.status[-1]]

    def final_positions(self) -> np.ndarray:
        """Each agent's last known position (a lost agent keeps where it was lost)."""
        return last_valid(self.positions)

    def gains(self) -> list[dict[str, Any]]:
        """Per group: its name, size, the law it ran and that law's gains."""
        groups = self.groups or self.scenario.all_groups()
        laws = self.laws or [g.law or self.scenario.law for g in groups]
        return [
            {"group": g.name or f"group {i}", "n_agents": len(g), "law": lw.name,
             "gains": {k: float(v) for k, v in lw.gains().items() if v is not None}}
            for i, (g, lw) in enumerate(zip(groups, laws, strict=True))
        ]  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """The run's summary: the contents of ``summary.json``, as a dict."""
        from ..output.io import summary

        return summary(self)

    def save(self, directory: str | Path, *, figure: bool = True) -> Path:
        """Write summary.json, trajectory.nc and (by default) figure.png, atomically."""
        from ..output.io import save_result

        return save_result(self, directory, figure=figure)

    def plot(self, ax=None, **kwargs):
        """Trajectories over footprints (and the cost) — see :func:`dfswarm.plot.plot_result`."""
        from ..output.plot import plot_result

        return plot_result(self, ax=ax, **kwargs)


def last_valid(positions: np.ndarray) -> np.ndarray:
    """For (T, N, 2) tracks, the last non-NaN position of each agent (NaN if never placed)."""
    ok = ~np.isnan(positions[..., 0])
    T = positions.shape[0]
    last = T - 1 - np.argmax(ok[::-1], axis=0)
    out = positions[last, np.arange(positions.shape[1])].copy()
    out[~ok.any(axis=0)] = np.nan
    return out
