"""dfswarm: cooperative control of swarms of autonomous vehicles with descriptor functions.

The public API, re-exported explicitly (nothing runs at import)::

    import dfswarm as dfs
    sc = dfs.load_scenario("fig4a")      # a bundled name or a path to a TOML file
    res = dfs.simulate(sc)               # Result: .time, .positions, .cost, .mode, ...
    res.save("runs/fig4a"); res.plot()
"""

from __future__ import annotations

from .engine import Engine, FieldState, Local, Slot
from .footprints import DiskFootprint, Footprint, GaussianFootprint, RasterFootprint, load_raster
from .grid import Grid
from .io import load_trajectory
from .laws import GradientLaw, Law, LawState, PotentialLaw, SwitchingLaw, make_law
from .scenario import AgentGroup, Event, RandomLosses, Scenario
from .schema import ScenarioError, bundled_scenarios, load_scenario, scenario_from_dict
from .simulate import Result, simulate
from .tasks import (
    DiskRegion,
    HingePenalty,
    PolygonRegion,
    RasterRegion,
    Schedule,
    Target,
    Task,
)

__version__ = "0.1.0"

__all__ = [
    "AgentGroup",
    "DiskFootprint",
    "DiskRegion",
    "Engine",
    "Event",
    "FieldState",
    "Footprint",
    "GaussianFootprint",
    "GradientLaw",
    "Grid",
    "HingePenalty",
    "Law",
    "LawState",
    "Local",
    "PolygonRegion",
    "PotentialLaw",
    "RandomLosses",
    "RasterFootprint",
    "RasterRegion",
    "Result",
    "Scenario",
    "ScenarioError",
    "Schedule",
    "Slot",
    "SwitchingLaw",
    "Target",
    "Task",
    "__version__",
    "bundled_scenarios",
    "load_raster",
    "load_scenario",
    "load_trajectory",
    "make_law",
    "scenario_from_dict",
    "simulate",
]
