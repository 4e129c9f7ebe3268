"""Control laws: gradient (Eq. 8), potential field (Eq. 15) and switching (Eq. 16)."""

from __future__ import annotations

from ..state import MODE_NAMES
from .base import GRADIENT, INACTIVE, POTENTIAL, Law, LawState
from .gradient import GradientLaw
from .potential import DEFAULT_BETA, PotentialLaw
from .switching import SwitchingLaw

LAWS = ("gradient", "potential", "switching")


def make_law(name: str, **gains: float) -> Law:
    """Build a law by name from flat gains (the keys of the scenario's ``[controller]``)."""
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r} (choose one of {', '.join(LAWS)})")
    g = {k: v for k, v in gains.items() if v is not None}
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
    "DEFAULT_BETA",
    "GRADIENT",
    "INACTIVE",
    "LAWS",
    "MODE_NAMES",
    "POTENTIAL",
    "GradientLaw",
    "Law",
    "LawState",
    "PotentialLaw",
    "SwitchingLaw",
    "make_law",
]
