"""Control laws: gradient (Eq. 8), potential field (Eq. 15) and switching (Eq. 16), and the
classical baselines: Lloyd (centroidal Voronoi), optimal assignment and ergodic coverage.

Every law is registered in :data:`LAWS` (what ``law = "..."`` names in a mission file); a new
law is one module and one :func:`register_law` call (docs/guide/extending.md)."""

from __future__ import annotations

from ..state import MODE_NAMES
from .assignment import AssignmentLaw
from .base import (
    BASELINE,
    GRADIENT,
    INACTIVE,
    LAWS,
    POTENTIAL,
    Gains,
    Law,
    LawState,
    build_law,
    gain_params,
    law_gains,
    law_params,
    law_settings,
    make_law,
    needs_global,
    register_law,
)
from .ergodic import ErgodicLaw
from .gradient import GradientLaw
from .lloyd import LloydLaw
from .potential import DEFAULT_BETA, PotentialLaw
from .switching import SwitchingLaw

for _cls in (GradientLaw, PotentialLaw, SwitchingLaw, LloydLaw, AssignmentLaw, ErgodicLaw):
    register_law(_cls)
DF_LAWS = ("gradient", "potential", "switching")  # the paper's descriptor-function laws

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
    "Gains",
    "GradientLaw",
    "Law",
    "LawState",
    "LloydLaw",
    "PotentialLaw",
    "SwitchingLaw",
    "build_law",
    "gain_params",
    "law_gains",
    "law_params",
    "law_settings",
    "make_law",
    "needs_global",
    "register_law",
]
