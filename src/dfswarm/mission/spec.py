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


class Limit:
    """A bound of a numeric key and the reason it is there, as field metadata.

    A value past it is refused with the reason (``must be <= 1e+09 (got 1e+308): <why>``); the
    JSON schema shows it as ``minimum`` / ``maximum`` with the reason in ``x-limit``, so the
    generated reference of every key lists it. Each bound keeps the arithmetic of a run finite.
    """

    def __init__(self, *, le: float, ge: float | None = None, why: str) -> None:
        self.le, self.ge, self.why = le, ge, why

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import core_schema

        return core_schema.no_info_after_validator_function(self._check, handler(source))

    def __get_pydantic_json_schema__(self, schema: Any, handler: Any) -> Any:
        out = handler(schema)
        out["maximum"] = min(self.le, out.get("maximum", self.le))
        if self.ge is not None:
            out["minimum"] = max(self.ge, out.get("minimum", self.ge))
        out["x-limit"] = self.why
        return out

    def _check(self, value: float) -> float:
        if value > self.le:
            raise PydanticCustomError(
                "limit", "must be <= {limit}", {"op": "<=", "limit": self.le, "why": self.why}
            )
        if self.ge is not None and value < self.ge:
            raise PydanticCustomError(
                "limit", "must be >= {limit}", {"op": ">=", "limit": self.ge, "why": self.why}
            )
        return value


# The bounds, by what they keep finite (a product or a power of two bounded numbers must not
# overflow, a bound must not refuse a mission anyone could mean).
MAX_EXTENT = 1e12  # |coordinate|: widths, cell areas and squared distances stay finite
COORDINATE = Limit(ge=-MAX_EXTENT, le=MAX_EXTENT,
                   why="coordinates lie within ±1e12 so that widths, areas and squared "
                   "distances stay finite")  # fmt: skip
LENGTH = Limit(le=1e13, why="no length needs to exceed the diagonal of the largest domain "
               "(coordinates within ±1e12), and its square stays finite")  # fmt: skip
SPEED = Limit(le=1e12, why="a vehicle this fast crosses the largest domain in a second: any "
              "faster is no limit, and speed × time must stay finite")  # fmt: skip
ACCEL = Limit(le=1e15, why="past this an acceleration limit is no limit at any time step, "
              "and accel × time² must stay finite")  # fmt: skip
TIME = Limit(ge=-1e12, le=1e12, why="times (s) within ±1e12 (31,700 years) keep step counts "
             "and time × speed finite")  # fmt: skip
RATE = Limit(le=1e9, why="a rate (1/s) past 1e9 acts fully within any time step, and "
             "rate × time must stay finite")  # fmt: skip
GAIN = Limit(le=1e9, why="a gain past 1e9 overflows the commands or throws every agent across "
             "the domain in one step")  # fmt: skip
LEVEL = Limit(le=1e6, why="DF amplitudes and demand levels past 1e6 overflow the cost "
              "max(0, E)^p over a swarm")  # fmt: skip
WEIGHT = Limit(le=1e6, why="weights past 1e6 overflow the weighted costs")
POWER = Limit(le=64.0, why="max(0, E)^p with p past 64 underflows to 0 for every E below "
              "about 1e-5 (and overflows above 1e5): the cost would vanish or explode")  # fmt: skip
RATIO = Limit(le=1e9, why="a threshold ratio past 1e9 overflows γ ∫ D_i dq")
ANGLE = Limit(ge=-1e6, le=1e6, why="headings (rad) past ±1e6 lose every digit of the angle")
COST = Limit(le=1e300, why="a cost past 1e300 is refused as infinite at t = 0")
STEPS = 10_000_000  # simulator.MAX_STEPS: the most steps a run may take
COUNT = Limit(le=STEPS, why="at most 10,000,000 steps in a run (the record must fit in memory)")
SEED = Limit(le=2**63 - 1, why="seeds are stored as 64-bit integers in trajectory.nc")
INDEX = Limit(le=2**31 - 1, why="agents are numbered with 32-bit integers")

Number = float  # strict: int accepted, bool and str refused, inf/nan refused
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Length = Annotated[float, Field(gt=0), LENGTH]
NonNegativeLength = Annotated[float, Field(ge=0), LENGTH]
Speed = Annotated[float, Field(gt=0), SPEED]
NonNegativeSpeed = Annotated[float, Field(ge=0), SPEED]
Gain = Annotated[float, Field(gt=0), GAIN]
NonNegativeGain = Annotated[float, Field(ge=0), GAIN]
Rate = Annotated[float, Field(gt=0), RATE]
Level = Annotated[float, Field(gt=0), LEVEL]
NonNegativeLevel = Annotated[float, Field(ge=0), LEVEL]
Weight = Annotated[float, Field(ge=0), WEIGHT]
Duration = Annotated[float, Field(ge=0), TIME]
PositiveDuration = Annotated[float, Field(gt=0), TIME]
Time = Annotated[float, TIME]
Angle = Annotated[float, ANGLE]
Seed = Annotated[int, Field(ge=0), SEED]
Index = Annotated[int, Field(ge=0), INDEX]
Steps = Annotated[int, Field(ge=1), COUNT]
MAX_NAME = 200  # characters: a name is shown on every progress line and in titles
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
Coordinate = Annotated[float, COORDINATE]
Point = Annotated[list[Coordinate], _exactly(2, "a point [x, y]")]
Points = Annotated[list[Point], Field(min_length=1)]
VELOCITY = Limit(ge=-SPEED.le, le=SPEED.le, why=SPEED.why)
Velocity = Annotated[list[Annotated[float, VELOCITY]], _exactly(2, "a velocity [vx, vy]")]
Interval = Annotated[list[Coordinate], _exactly(2, "[min, max]")]
Bounds = Annotated[list[Interval], _exactly(2, "[[xmin, xmax], [ymin, ymax]]")]
WAYPOINT = Limit(ge=-MAX_EXTENT, le=MAX_EXTENT, why="times (s) and coordinates lie within ±1e12")
Waypoint = Annotated[list[Annotated[float, WAYPOINT]], _exactly(3, "a row [t, x, y]")]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class DomainSpec(_Table):
    bounds: Bounds
    spacing: Length


class FootprintSpec(_Table):
    shape: Literal["gaussian", "disk", "raster"]
    amplitude: Level = 1.0
    sigma: Length | None = None
    radius: Length | None = None
    edge: Length | None = None
    file: Name | None = None
    cell: Length | None = None
    oriented: bool = False
    scale: Level = 1.0


class ControllerSpec(_Table):
    law: Literal["gradient", "potential", "switching", "lloyd", "assignment", "ergodic"] | None = (
        None
    )
    alpha: Gain | None = None
    alpha_heading: NonNegativeGain | None = None
    beta: Gain | None = None
    gamma_pf: Gain | None = None
    gamma_d: Gain | None = None
    turn_gain: NonNegativeGain | None = None
    gamma: Annotated[float, Field(ge=0), RATIO] | None = None
    neighborhood: Length | None = None
    cruise_speed: NonNegativeSpeed | None = None

    # the classical baselines' gains (see dfswarm.sim.laws.lloyd, assignment, ergodic)
    lloyd_gain: Gain | None = None
    lloyd_density: Literal["desired", "error"] | None = None
    assign_gain: Gain | None = None
    assign_speed: Speed | None = None
    ergodic_coefficients: Annotated[int, Field(ge=1, le=64)] | None = None
    ergodic_speed: Speed | None = None


class VehicleSpec(_Table):
    """``[agents.vehicle]``: the group's vehicle model and its limits (units/s, rad/s, units/s²)."""

    model: Literal["single_integrator", "unicycle", "double_integrator"] = "single_integrator"
    max_speed: Speed | None = None
    min_speed: NonNegativeSpeed | None = None
    max_turn_rate: Rate | None = None
    heading_gain: Gain | None = None
    max_accel: Annotated[float, Field(gt=0), ACCEL] | None = None


class AgentSpec(_Table):
    footprint: Name | None = None
    tasks: dict[Name, Name] | None = None
    primary: Name | None = None
    weights: dict[Name, Weight] | None = None
    positions: Points
    headings: Any = None  # a number or one per agent: checked when the group is built
    max_speed: Speed | None = None
    name: Annotated[str, Field(max_length=MAX_NAME)] = ""
    controller: ControllerSpec | None = None
    vehicle: VehicleSpec | None = None


class TargetSpec(_Table):
    footprint: Name
    positions: Points | None = None
    velocity: Velocity | None = None
    waypoints: Annotated[list[Waypoint], Field(min_length=1)] | None = None
    heading: Angle = 0.0
    appear: Time | None = None
    vanish: Time | None = None


class RegionSpec(_Table):
    shape: Literal["disk", "polygon", "raster"]
    center: Point | None = None
    radius: Length | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None
    file: Name | None = None
    bounds: Bounds | None = None
    level: NonNegativeLevel = 1.0
    appear: Time | None = None
    vanish: Time | None = None


class TaskSettings(_Table):
    name: Name = "task"
    weight: Weight = 1.0
    penalty_power: Annotated[float, Field(gt=1), POWER] = 2.0
    sigma: Any = 1.0  # a number >= 0 or an image file: checked when the task is built


class TaskSpec(TaskSettings):
    name: Name
    targets: list[TargetSpec] = []
    regions: list[RegionSpec] = []


class SimulationSpec(_Table):
    dt: PositiveDuration = 0.05
    duration: Duration = 40.0
    stop_tolerance: Annotated[float, Field(ge=0), COST] | None = None
    record_every: Steps = 1


class ReassignSpec(_Table):
    agents: Annotated[list[Index], Field(min_length=1)]
    tasks: dict[Name, Name] | None = None
    footprint: Name | None = None
    primary: Name | None = None


class EventSpec(_Table):
    time: Time
    lose: list[Index] = []
    add: AgentSpec | None = None
    reassign: ReassignSpec | None = None


class LossesSpec(_Table):
    rate: Annotated[float, Field(ge=0), RATE]
    seed: Seed = 0
    start: Duration = 0.0


class SafetySpec(_Table):
    """``[safety]``: the separation the filter keeps and how it reports agents it holds."""

    min_separation: Length | None = None
    decay: Annotated[float, Field(gt=0, le=1)] = 0.5  # CBF rate: h' >= (1 - decay) h per step
    hold_time: PositiveDuration = 5.0  # s: an agent held still this long is reported (deadlock)


class ObstacleSpec(_Table):
    """``[[obstacles]]``: a keep-out zone (no agent may enter; footprints still see into it)."""

    shape: Literal["disk", "polygon"]
    center: Point | None = None
    radius: Length | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None


class CommunicationSpec(_Table):
    knowledge: Literal["global", "neighbors", "gossip"] = "global"
    range: NonNegativeLength | None = None  # length units; omitted: everyone hears everyone
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability a message is dropped
    delay: Annotated[int, Field(ge=0), COUNT] = 0  # steps
    period: Steps = 1  # steps between broadcasts
    max_age: Duration | None = None  # s; omitted: never forgotten
    seed: Seed = 0


class ScenarioSpec(_Table):
    name: Name | None = None
    description: str = ""
    domain: DomainSpec
    footprints: dict[Name, FootprintSpec]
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
            if len(part) > 60:  # a hostile key: enough of it to find it
                part = part[:57] + "..."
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
    if kind == "limit":  # a Limit: the bound and the reason it exists
        return f"must be {ctx['op']} {_num(ctx['limit'])}{got}: {ctx['why']}"
    if kind == "too_short":
        if ctx.get("min_length") == 1:
            return "must not be empty"
        return f"needs at least {ctx['min_length']} items (got {ctx['actual_length']})"
    if kind == "too_long":
        return f"takes at most {ctx['max_length']} items (got {ctx['actual_length']})"
    if kind == "string_too_long":  # (the value itself is not repeated: it is long)
        return f"takes at most {ctx['max_length']} characters (got {len(err.get('input', ''))})"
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
