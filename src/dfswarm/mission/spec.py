"""The scenario schema: strict pydantic models of every TOML table.

Every table refuses unknown keys, numbers must be finite and a string is never read as a
number. What needs the whole file (names exist, points in the domain, events within the run)
is checked while building, in :mod:`dfswarm.build`. The format is documented in the README.
"""

from __future__ import annotations

import datetime
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field
from pydantic_core import PydanticCustomError

MAX_CELLS = 100_000_000  # 800 MB per float field: past this a run cannot fit in memory

Loc = tuple[str | int, ...]


class Invalid(Exception):
    """A problem at a key path, raised while building; becomes a ScenarioError."""

    def __init__(self, loc: Loc, problem: str) -> None:
        super().__init__(problem)
        self.loc, self.problem = loc, problem


# --------------------------------------------------------------------------- the schema
def _exactly(n: int, what: str):
    def check(v: list) -> list:
        if len(v) != n:
            raise PydanticCustomError("length", "expected {what}", {"what": what})
        return v

    return AfterValidator(check)


Number = float  # strict: int accepted, bool and str refused, inf/nan refused
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Index = Annotated[int, Field(ge=0)]
Name = Annotated[str, Field(min_length=1)]
Point = Annotated[list[float], _exactly(2, "a point [x, y]")]
Points = Annotated[list[Point], Field(min_length=1)]
Interval = Annotated[list[float], _exactly(2, "[min, max]")]
Bounds = Annotated[list[Interval], _exactly(2, "[[xmin, xmax], [ymin, ymax]]")]
Waypoint = Annotated[list[float], _exactly(3, "a row [t, x, y]")]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class DomainSpec(_Table):
    bounds: Bounds
    spacing: Positive


class FootprintSpec(_Table):
    shape: Literal["gaussian", "disk", "raster"]
    amplitude: Positive = 1.0
    sigma: Positive | None = None
    radius: Positive | None = None
    edge: Positive | None = None
    file: Name | None = None
    cell: Positive | None = None
    oriented: bool = False
    scale: Positive = 1.0


class ControllerSpec(_Table):
    law: Literal["gradient", "potential", "switching", "lloyd", "assignment", "ergodic"] | None = (
        None
    )
    alpha: Positive | None = None
    alpha_heading: NonNegative | None = None
    beta: Positive | None = None
    gamma_pf: Positive | None = None
    gamma_d: Positive | None = None
    turn_gain: NonNegative | None = None
    gamma: NonNegative | None = None
    neighborhood: Positive | None = None
    cruise_speed: NonNegative | None = None

    # the classical baselines' gains (see dfswarm.sim.laws.lloyd, assignment, ergodic)
    lloyd_gain: Positive | None = None
    lloyd_density: Literal["desired", "error"] | None = None
    lloyd_empty: Literal["centroid", "stay"] | None = None
    assign_gain: Positive | None = None
    assign_speed: Positive | None = None
    ergodic_coefficients: Annotated[int, Field(ge=1, le=64)] | None = None
    ergodic_speed: Positive | None = None


class VehicleSpec(_Table):
    """``[agents.vehicle]``: the group's vehicle model and its limits (units/s, rad/s, units/s²)."""

    model: Literal["single_integrator", "unicycle", "double_integrator"] = "single_integrator"
    max_speed: Positive | None = None
    min_speed: NonNegative | None = None
    max_turn_rate: Positive | None = None
    heading_gain: Positive | None = None
    max_accel: Positive | None = None


class AgentSpec(_Table):
    footprint: Name | None = None
    tasks: dict[str, Name] | None = None
    primary: Name | None = None
    weights: dict[str, NonNegative] | None = None
    positions: Points
    headings: Any = None  # a number or one per agent: checked when the group is built
    max_speed: Positive | None = None
    name: str = ""
    controller: ControllerSpec | None = None
    vehicle: VehicleSpec | None = None


class TargetSpec(_Table):
    footprint: Name
    positions: Points | None = None
    velocity: Point | None = None
    waypoints: Annotated[list[Waypoint], Field(min_length=1)] | None = None
    heading: Number = 0.0
    appear: Number | None = None
    vanish: Number | None = None


class RegionSpec(_Table):
    shape: Literal["disk", "polygon", "raster"]
    center: Point | None = None
    radius: Positive | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None
    file: Name | None = None
    bounds: Bounds | None = None
    level: NonNegative = 1.0
    appear: Number | None = None
    vanish: Number | None = None


class TaskSettings(_Table):
    name: Name = "task"
    weight: NonNegative = 1.0
    penalty_power: Annotated[float, Field(gt=1)] = 2.0
    sigma: Any = 1.0  # a number >= 0 or an image file: checked when the task is built


class TaskSpec(TaskSettings):
    name: Name
    targets: list[TargetSpec] = []
    regions: list[RegionSpec] = []


class SimulationSpec(_Table):
    dt: Positive = 0.05
    duration: NonNegative = 40.0
    stop_tolerance: NonNegative | None = None
    record_every: Annotated[int, Field(ge=1)] = 1


class ReassignSpec(_Table):
    agents: Annotated[list[Index], Field(min_length=1)]
    tasks: dict[str, Name] | None = None
    footprint: Name | None = None
    primary: Name | None = None


class EventSpec(_Table):
    time: Number
    lose: list[Index] = []
    add: AgentSpec | None = None
    reassign: ReassignSpec | None = None


class LossesSpec(_Table):
    rate: NonNegative
    seed: Index = 0
    start: NonNegative = 0.0


class SafetySpec(_Table):
    """``[safety]``: the separation the filter keeps and how it reports agents it holds."""

    min_separation: Positive | None = None
    decay: Annotated[float, Field(gt=0, le=1)] = 0.5  # CBF rate: h' >= (1 - decay) h per step
    hold_time: Positive = 5.0  # s: an agent held still this long is reported (deadlock)


class ObstacleSpec(_Table):
    """``[[obstacles]]``: a keep-out zone (no agent may enter; footprints still see into it)."""

    shape: Literal["disk", "polygon"]
    center: Point | None = None
    radius: Positive | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None


class CommunicationSpec(_Table):
    knowledge: Literal["global", "neighbors", "gossip"] = "global"
    range: NonNegative | None = None  # length units; omitted: everyone hears everyone
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability a message is dropped
    delay: Annotated[int, Field(ge=0)] = 0  # steps
    period: Annotated[int, Field(ge=1)] = 1  # steps between broadcasts
    max_age: NonNegative | None = None  # s; omitted: never forgotten
    seed: Index = 0


class ScenarioSpec(_Table):
    name: Name | None = None
    description: str = ""
    domain: DomainSpec
    footprints: dict[str, FootprintSpec]
    agents: Annotated[list[AgentSpec], Field(min_length=1)]
    targets: list[TargetSpec] | None = None
    regions: list[RegionSpec] | None = None
    task: TaskSettings | None = None
    tasks: Annotated[list[TaskSpec], Field(min_length=1)] | None = None
    controller: ControllerSpec = ControllerSpec()
    simulation: SimulationSpec = SimulationSpec()
    events: list[EventSpec] = []
    losses: LossesSpec | None = None
    safety: SafetySpec | None = None
    obstacles: list[ObstacleSpec] = []

    communication: CommunicationSpec | None = None


# keys that belong to each shape (beyond `shape`); the others are refused for that shape
_FOOTPRINT_KEYS = {
    "gaussian": ("amplitude", "sigma", "radius"),
    "disk": ("amplitude", "radius", "edge"),
    "raster": ("file", "cell", "oriented", "scale"),
}
_FOOTPRINT_REQUIRED = {"gaussian": ("sigma",), "disk": ("radius",), "raster": ("file", "cell")}
_REGION_KEYS = {
    "disk": ("center", "radius"),
    "polygon": ("vertices",),
    "raster": ("file", "bounds"),
}
_REGION_COMMON = ("level", "appear", "vanish")
_VEHICLE_KEYS = {
    "single_integrator": ("max_speed",),
    "unicycle": ("max_speed", "min_speed", "max_turn_rate", "heading_gain"),
    "double_integrator": ("max_accel", "max_speed"),
}
_VEHICLE_REQUIRED = {
    "single_integrator": (),
    "unicycle": ("max_speed", "max_turn_rate"),
    "double_integrator": ("max_accel",),
}


# --------------------------------------------------------------------------- messages
def key_path(loc: Loc) -> str:
    """``('agents', 0, 'positions', 1)`` → ``agents[0].positions[1]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            name = part if re.fullmatch(r"[A-Za-z0-9_-]+", part) else f'"{part}"'
            out += f".{name}" if out else name
    return out


def _show(value: Any, limit: int = 60) -> str:
    """A value as the file would write it (true, 'abc', [1.0, 2.0]), shortened if long."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        s = "true" if value else "false"
    elif isinstance(value, str | int | float):
        s = repr(value)
    elif isinstance(value, list | tuple | np.ndarray):
        s = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, datetime.date | datetime.time):
        s = value.isoformat()  # TOML dates and times, as the file wrote them
    elif isinstance(value, Mapping):
        s = "{" + ", ".join(f"{k} = {_show(v, limit)}" for k, v in value.items()) + "}"
    else:
        s = repr(value)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _num(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _problem(err: Mapping[str, Any]) -> str:
    """A pydantic error as a short phrase in the file's terms."""
    kind, ctx = err["type"], err.get("ctx") or {}
    got = f" (got {_show(err.get('input'))})"
    simple = {
        "missing": "missing required key",
        "extra_forbidden": "unknown key",
    }
    typed = {
        "finite_number": "must be a finite number",
        "float_type": "expected a number",
        "float_parsing": "expected a number",
        "int_type": "expected an integer",
        "int_parsing": "expected an integer",
        "int_from_float": "expected an integer",
        "bool_type": "expected true or false",
        "string_type": "expected a string",
        "list_type": "expected a list",
        "tuple_type": "expected a list",
        "dict_type": "expected a table",
        "model_type": "expected a table",
        "model_attributes_type": "expected a table",
    }
    bounds = {
        "greater_than": ("gt", ">"),
        "greater_than_equal": ("ge", ">="),
        "less_than": ("lt", "<"),
        "less_than_equal": ("le", "<="),
    }
    if kind in simple:
        return simple[kind]
    if kind in typed:
        return typed[kind] + got
    if kind in bounds:
        key, op = bounds[kind]
        return f"must be {op} {_num(ctx[key])}{got}"
    if kind == "too_short":
        if ctx.get("min_length") == 1:
            return "must not be empty"
        return f"needs at least {ctx['min_length']} items (got {ctx['actual_length']})"
    if kind == "too_long":
        return f"takes at most {ctx['max_length']} items (got {ctx['actual_length']})"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "literal_error":
        return f"must be {ctx['expected']}{got}"
    if kind == "length":
        return f"expected {ctx['what']}{got}"
    msg = str(err.get("msg", kind))
    return msg[:1].lower() + msg[1:] + got


def given(model: BaseModel) -> list[str]:
    """Keys the file set on ``model``, in schema order."""
    return [k for k in type(model).model_fields if k in model.model_fields_set]


def key_at(loc: Loc, i: int) -> str:
    """The dotted key of item ``i`` under ``loc``."""
    return key_path((*loc, i))
