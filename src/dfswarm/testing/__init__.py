"""Conformance checks for plug-ins, shipped with the package (in the spirit of scikit-learn's
``check_estimator`` and Gymnasium's ``check_env``): run one on your footprint, law, vehicle
model, safety filter or knowledge model before you fly it::

    from dfswarm.testing import check_footprint, check_law, check_vehicle
    check_footprint(MyFootprint(...))     # raises ConformanceError, or returns what it checked

Each check builds a small mission of its own around the plug-in, runs it the ways the
simulator will (the fast backend and the reference, global and decentralised fields, a few
steps of a run) and compares what must agree: values against the reference backend, pose
derivatives and −∂J/∂p against finite differences, commands under exact decentralised
knowledge against global ones. A failure is one :class:`ConformanceError` naming the check
and what it found; success returns the list of checks that ran. The test suite runs every
check on every built-in (tests/test_contracts.py).
"""

from __future__ import annotations

from .checks import ConformanceError, isolated_registries
from .footprints import check_footprint
from .laws import check_law
from .plugins import check_knowledge, check_safety_filter
from .vehicles import check_vehicle

__all__ = [
    "ConformanceError",
    "check_footprint",
    "check_knowledge",
    "check_law",
    "check_safety_filter",
    "check_vehicle",
    "isolated_registries",
]
