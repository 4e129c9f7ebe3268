"""Measures of one run, the same for every law, for side-by-side comparisons and sweeps.

Each takes a :class:`dfswarm.Result` and returns a number: the final mission cost J (Eq. 7),
the locational cost H of Lloyd's algorithm under φ = Σ_k w_k D*_k, the fraction of the demand
covered, the time to 90 % of the cost reduction, the mean path length, the minimum separation
between active agents and the wall time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.voronoi import locational_cost
from ..sim.state import Status

if TYPE_CHECKING:
    from ..sim.result import Result

METRICS = (
    "final_cost",
    "locational_cost",
    "coverage",
    "time_to_90",
    "path_length",
    "min_separation",
    "wall_time_s",
)
UNITS = {"time_to_90": "s", "path_length": "m per agent", "min_separation": "m",
         "wall_time_s": "s"}  # fmt: skip


def _weights(result: Result) -> list[float]:
    return [t.weight for t in result.scenario.tasks]


def demand_density(result: Result) -> np.ndarray:
    """φ = Σ_k w_k D*_k at the end of the run."""
    out = np.zeros_like(result.final_desired[0])
    for w, d in zip(_weights(result), result.final_desired, strict=True):
        out += w * d
    return out


def final_active_positions(result: Result) -> np.ndarray:
    """The final positions of the agents still active at the end, (m, 2)."""
    p = result.positions[-1]
    return p[(result.status[-1] == Status.ACTIVE) & np.isfinite(p).all(axis=1)]


def locational(result: Result) -> float:
    """H = Σ_i ∫_{V_i} ‖q − p_i‖² φ dq at the final positions of the active agents."""
    return locational_cost(result.scenario.grid, final_active_positions(result),
                           demand_density(result))  # fmt: skip


def coverage(result: Result) -> float:
    """1 − ∫ max(0, E) / ∫ D*: the share of the final demand that is met (1 = all of it)."""
    w = _weights(result)
    need = sum(wk * float(np.sum(d)) for wk, d in zip(w, result.final_desired, strict=True))
    unmet = sum(wk * float(np.sum(np.maximum(e, 0.0)))
                for wk, e in zip(w, result.final_error, strict=True))  # fmt: skip
    return 1.0 - unmet / need if need > 0 else float("nan")


def time_to_fraction(result: Result, fraction: float = 0.9) -> float:
    """First time J has fallen by ``fraction`` of its total fall J(0) − J(T) (NaN: no fall)."""
    J = result.cost
    drop = J[0] - J[-1]
    if not drop > 0:
        return float("nan")
    hit = np.flatnonzero(J <= J[0] - fraction * drop)
    return float(result.time[hit[0]])


def path_length(result: Result) -> float:
    """Mean distance travelled per agent (only while active)."""
    p = result.positions
    step = np.linalg.norm(np.diff(p, axis=0), axis=2)
    moving = (result.status[1:] == Status.ACTIVE) & np.isfinite(step)
    per_agent = np.where(moving, step, 0.0).sum(axis=0)
    return float(per_agent.mean()) if per_agent.size else 0.0


def min_separation(result: Result) -> float:
    """Smallest distance between two active agents over the whole run (inf: one agent)."""
    best = np.inf
    for p, s in zip(result.positions, result.status, strict=True):
        q = p[(s == Status.ACTIVE) & np.isfinite(p).all(axis=1)]
        if len(q) > 1:
            d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2)
            d[np.diag_indices(len(q))] = np.inf
            best = min(best, float(d.min()))
    return best


def run_metrics(result: Result) -> dict[str, Any]:
    """Every measure of :data:`METRICS` for one run."""
    return {
        "final_cost": float(result.cost[-1]),
        "locational_cost": locational(result),
        "coverage": coverage(result),
        "time_to_90": time_to_fraction(result, 0.9),
        "path_length": path_length(result),
        "min_separation": min_separation(result),
        "wall_time_s": float(result.wall_time_s),
    }
