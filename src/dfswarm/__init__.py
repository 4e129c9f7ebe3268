"""dfswarm: cooperative control of swarms of autonomous vehicles with descriptor functions.

The public API, re-exported explicitly and loaded lazily (PEP 562): ``import dfswarm`` costs
nothing, and each name imports its module when first used::

    import dfswarm as dfs
    sc = dfs.load_scenario("fig4a")      # a bundled name or a path to a TOML file
    res = dfs.simulate(sc)               # Result: .time, .positions, .cost, .mode, ...
    res.save("runs/fig4a"); res.plot()

    sim = dfs.Simulator(sc)              # the same run, one step at a time
    state = sim.reset()
    state, info = sim.step(state, command={0: (1.0, 0.0)})

Layers (each imports only those below it): ``core`` (grid, DFs, tasks, kernels, fields) →
``sim`` (scenario, laws, dynamics, simulator, recorder) → ``mission`` (TOML files) and
``output`` (files, figures) → ``paper`` (the reproduction) → ``apps`` (command line, bench).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .core.version import __version__

_EXPORTS = {
    "Grid": "core.grid",
    "Fields": "core.fields",
    "param": "core.params",
    "check_params": "core.params",
    "FOOTPRINTS": "core.footprints",
    "register_footprint": "core.footprints",
    "LAWS": "sim.laws",
    "register_law": "sim.laws",
    "law_gains": "sim.laws",
    "VEHICLES": "sim.dynamics",
    "register_vehicle": "sim.dynamics",
    "KNOWLEDGE": "sim.information",
    "Knowledge": "sim.information",
    "register_knowledge": "sim.information",
    "SAFETY_FILTERS": "sim.safety",
    "register_safety_filter": "sim.safety",
    "Context": "sim.context",
    "DiskFootprint": "core.footprints",
    "Footprint": "core.footprints",
    "GaussianFootprint": "core.footprints",
    "RasterFootprint": "core.footprints",
    "AltitudeFootprint": "core.altitude",
    "CameraFootprint": "core.altitude",
    "ScaledFootprint": "core.altitude",
    "Quality": "core.altitude",
    "AltitudeLimits": "sim.altitude",
    "load_raster": "core.footprints",
    "DiskRegion": "core.tasks",
    "HingePenalty": "core.tasks",
    "PolygonRegion": "core.tasks",
    "RasterRegion": "core.tasks",
    "Schedule": "core.tasks",
    "Target": "core.tasks",
    "Task": "core.tasks",
    "Slot": "core.binding",
    "Local": "core.binding",
    "Engine": "core.engine",
    "FieldState": "core.field_state",
    "GradientLaw": "sim.laws",
    "Law": "sim.laws",
    "LawState": "sim.laws",
    "PotentialLaw": "sim.laws",
    "SwitchingLaw": "sim.laws",
    "make_law": "sim.laws",
    "LloydLaw": "sim.laws",
    "AssignmentLaw": "sim.laws",
    "ErgodicLaw": "sim.laws",
    "AgentGroup": "sim.scenario",
    "Event": "sim.scenario",
    "RandomLosses": "sim.scenario",
    "Scenario": "sim.scenario",
    "Communication": "sim.information",
    "Mode": "sim.state",
    "SimState": "sim.state",
    "Status": "sim.state",
    "SingleIntegrator": "sim.dynamics",
    "Vehicle": "sim.dynamics",
    "Unicycle": "sim.dynamics",
    "DoubleIntegrator": "sim.dynamics",
    "SafetyConfig": "sim.safety",
    "SafetyFilter": "sim.safety",
    "DiskZone": "core.zones",
    "PolygonZone": "core.zones",
    "CommandError": "sim.simulator",
    "Evaluation": "sim.simulator",
    "SimulationError": "sim.simulator",
    "Simulator": "sim.simulator",
    "StepInfo": "sim.simulator",
    "Recorder": "sim.recorder",
    "Result": "sim.result",
    "simulate": "sim.simulate",
    "ScenarioError": "mission.load",
    "bundled_scenarios": "mission.load",
    "load_scenario": "mission.load",
    "scenario_from_dict": "mission.load",
    "load_trajectory": "output.io",
    "run_metrics": "output.metrics",
    "compare": "apps.compare",
    "sweep": "apps.sweep",
}

__all__ = [
    "FOOTPRINTS",
    "KNOWLEDGE",
    "LAWS",
    "SAFETY_FILTERS",
    "VEHICLES",
    "AgentGroup",
    "AltitudeFootprint",
    "AltitudeLimits",
    "AssignmentLaw",
    "CameraFootprint",
    "CommandError",
    "Communication",
    "Context",
    "DiskFootprint",
    "DiskRegion",
    "DiskZone",
    "DoubleIntegrator",
    "Engine",
    "ErgodicLaw",
    "Evaluation",
    "Event",
    "FieldState",
    "Fields",
    "Footprint",
    "GaussianFootprint",
    "GradientLaw",
    "Grid",
    "HingePenalty",
    "Knowledge",
    "Law",
    "LawState",
    "LloydLaw",
    "Local",
    "Mode",
    "PolygonRegion",
    "PolygonZone",
    "PotentialLaw",
    "Quality",
    "RandomLosses",
    "RasterFootprint",
    "RasterRegion",
    "Recorder",
    "Result",
    "SafetyConfig",
    "SafetyFilter",
    "ScaledFootprint",
    "Scenario",
    "ScenarioError",
    "Schedule",
    "SimState",
    "SimulationError",
    "Simulator",
    "SingleIntegrator",
    "Slot",
    "Status",
    "StepInfo",
    "SwitchingLaw",
    "Target",
    "Task",
    "Unicycle",
    "Vehicle",
    "__version__",
    "bundled_scenarios",
    "check_params",
    "compare",
    "law_gains",
    "load_raster",
    "load_scenario",
    "load_trajectory",
    "make_law",
    "param",
    "register_footprint",
    "register_knowledge",
    "register_law",
    "register_safety_filter",
    "register_vehicle",
    "run_metrics",
    "scenario_from_dict",
    "simulate",
    "sweep",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dfswarm' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # what type checkers and IDEs see: the same names, imported eagerly
    from .apps.compare import compare
    from .apps.sweep import sweep
    from .core.altitude import AltitudeFootprint, CameraFootprint, Quality, ScaledFootprint
    from .core.binding import Local, Slot
    from .core.engine import Engine
    from .core.field_state import FieldState
    from .core.fields import Fields
    from .core.footprints import (
        FOOTPRINTS,
        DiskFootprint,
        Footprint,
        GaussianFootprint,
        RasterFootprint,
        load_raster,
        register_footprint,
    )
    from .core.grid import Grid
    from .core.params import check_params, param
    from .core.tasks import (
        DiskRegion,
        HingePenalty,
        PolygonRegion,
        RasterRegion,
        Schedule,
        Target,
        Task,
    )
    from .core.zones import DiskZone, PolygonZone
    from .mission.load import ScenarioError, bundled_scenarios, load_scenario, scenario_from_dict
    from .output.io import load_trajectory
    from .output.metrics import run_metrics
    from .sim.altitude import AltitudeLimits
    from .sim.context import Context
    from .sim.dynamics import (
        VEHICLES,
        DoubleIntegrator,
        SingleIntegrator,
        Unicycle,
        Vehicle,
        register_vehicle,
    )
    from .sim.information import KNOWLEDGE, Communication, Knowledge, register_knowledge
    from .sim.laws import (
        LAWS,
        AssignmentLaw,
        ErgodicLaw,
        GradientLaw,
        Law,
        LawState,
        LloydLaw,
        PotentialLaw,
        SwitchingLaw,
        law_gains,
        make_law,
        register_law,
    )
    from .sim.recorder import Recorder
    from .sim.result import Result
    from .sim.safety import SAFETY_FILTERS, SafetyConfig, SafetyFilter, register_safety_filter
    from .sim.scenario import AgentGroup, Event, RandomLosses, Scenario
    from .sim.simulate import simulate
    from .sim.simulator import (
        CommandError,
        Evaluation,
        SimulationError,
        Simulator,
        StepInfo,
    )
    from .sim.state import Mode, SimState, Status
