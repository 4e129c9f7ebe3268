"""Control laws: gradient (Eq. 8), potential field (Eq. 15) and switching (Eq. 16), and the
classical baselines: Lloyd (centroidal Voronoi), optimal assignment and ergodic coverage."""

from __future__ import annotations

from typing import Any

from ..state import MODE_NAMES
from .assignment import AssignmentLaw
from .base import BASELINE, GRADIENT, INACTIVE, POTENTIAL, Law, LawState
from .ergodic import ErgodicLaw
from .gradient import GradientLaw
from .lloyd import LloydLaw
from .potential import DEFAULT_BETA, PotentialLaw
from .switching import SwitchingLaw

LAWS = ("gradient", "potential", "switching", "lloyd", "assignment", "ergodic")
DF_LAWS = ("gradient", "potential", "switching")  # the paper's descriptor-function laws
# the gains each baseline reads from a flat [controller] table
_BASELINE_KEYS = {
    "lloyd": (LloydLaw, ("lloyd_gain", "lloyd_density", "lloyd_empty")),
    "assignment": (AssignmentLaw, ("assign_gain", "assign_speed")),
    "ergodic": (ErgodicLaw, ("ergodic_coefficients", "ergodic_speed")),
}


def make_law(name: str, **gains: Any) -> Law:
    """Build a law by name from flat gains (the keys of the scenario's ``[controller]``)."""
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r} (choose one of {', '.join(LAWS)})")
    g = {k: v for k, v in gains.items() if v is not None}
    if name in _BASELINE_KEYS:
        cls, keys = _BASELINE_KEYS[name]
        return cls(**{k: g[k] for k in keys if k in g})
    grad = GradientLaw(
        **{k: g[k] for k in ("alpha", "alpha_heading") if k in g},
    )
    pot = PotentialLaw(**{k: g[k] for k in ("beta", "gamma_pf", "gamma_d", "turn_gain") if k in g})
    if name == "gradient":
        return grad
    if name == "potential":
        return pot
    sw = {k: g[k] for k in ("gamma", "neighborhood", "cruise_speed") if k in g}
    return SwitchingLaw(gradient=grad, potential=pot, **sw)


__all__ = [
    "BASELINE",
    "DEFAULT_BETA",
    "DF_LAWS",
    "GRADIENT",
    "INACTIVE",
    "LAWS",
    "MODE_NAMES",
    "POTENTIAL",
    "AssignmentLaw",
    "ErgodicLaw",
    "GradientLaw",
    "Law",
    "LawState",
    "LloydLaw",
    "PotentialLaw",
    "SwitchingLaw",
    "make_law",
]
