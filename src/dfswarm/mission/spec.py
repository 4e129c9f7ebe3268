"""The scenario schema: strict pydantic models of every TOML table.

Every table refuses unknown keys, numbers must be finite and a string is never read as a
number. What needs the whole file (names exist, points in the domain, events within the run)
is checked while building, in :mod:`dfswarm.build`. The format is documented in
docs/reference/mission.md (generated from these models).

The plug-in tables take their keys from the registries (:mod:`dfswarm.mission.plugins`):
``[controller]`` the registered laws' gains (checked here, against :func:`gains_model`),
``[footprints.NAME]`` and ``[agents.vehicle]`` their shape's or model's parameters (checked
by the builder, which knows the shape).
"""

from __future__ import annotations

import datetime
import functools
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ModelWrapValidatorHandler,
    create_model,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ..core import altitude as _altitude  # noqa: F401  (registers camera, scale_with_altitude)
from ..core import limits
from ..sim.communication import MAX_ACCURACY

if TYPE_CHECKING:
    from ..core.params import Param
    from ..core.registry import Registry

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


class _Items:
    """JSON Schema metadata only: an array of exactly ``n`` items (``_exactly`` validates it)."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __get_pydantic_json_schema__(self, core_schema: Any, handler: Any) -> dict[str, Any]:
        return {**handler(core_schema), "minItems": self.n, "maxItems": self.n}


class Limit:
    """A bound of a numeric key and the reason it is there, as field metadata.

    A value past it is refused with the reason (``must be <= 1e+09 (got 1e+308): <why>``); the
    JSON schema shows it as ``minimum`` / ``maximum`` with the reason in ``x-limit``, so the
    generated reference of every key lists it. Each bound keeps the arithmetic of a run finite.
    """

    def __init__(self, *, le: float, ge: float | None = None, why: str) -> None:
        self.le, self.ge, self.why = le, ge, why

    @classmethod
    def of(cls, bound: limits.Bound) -> Limit:
        """The schema's form of a :class:`dfswarm.core.limits.Bound`."""
        return cls(le=bound.le, ge=bound.ge, why=bound.why)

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


# The bounds, by what they keep finite (:mod:`dfswarm.core.limits`, shared with the plug-ins'
# declared parameters), as the schema's field metadata.
MAX_EXTENT = limits.MAX_EXTENT
STEPS = limits.STEPS
COORDINATE = Limit.of(limits.COORDINATE)
LENGTH = Limit.of(limits.LENGTH)
SPEED = Limit.of(limits.SPEED)
ACCEL = Limit.of(limits.ACCEL)
TIME = Limit.of(limits.TIME)
RATE = Limit.of(limits.RATE)
GAIN = Limit.of(limits.GAIN)
LEVEL = Limit.of(limits.LEVEL)
WEIGHT = Limit.of(limits.WEIGHT)
POWER = Limit.of(limits.POWER)
RATIO = Limit.of(limits.RATIO)
ANGLE = Limit.of(limits.ANGLE)
COST = Limit.of(limits.COST)
COUNT = Limit.of(limits.COUNT)
SEED = Limit.of(limits.SEED)
INDEX = Limit.of(limits.INDEX)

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
Point = Annotated[list[Coordinate], _exactly(2, "a point [x, y]"), _Items(2)]
Points = Annotated[list[Point], Field(min_length=1)]
VELOCITY = Limit(ge=-SPEED.le, le=SPEED.le, why=SPEED.why)
Velocity = Annotated[
    list[Annotated[float, VELOCITY]], _exactly(2, "a velocity [vx, vy]"), _Items(2)
]
Interval = Annotated[list[Coordinate], _exactly(2, "[min, max]"), _Items(2)]
Bounds = Annotated[list[Interval], _exactly(2, "[[xmin, xmax], [ymin, ymax]]"), _Items(2)]
WAYPOINT = Limit(ge=-MAX_EXTENT, le=MAX_EXTENT, why="times (s) and coordinates lie within ±1e12")
# past half the coarse cells outgrow the footprints whose fields they sum
ACCURACY = Limit(le=MAX_ACCURACY, why="a coarser grid than that misses the footprints it sums")
Waypoint = Annotated[list[Annotated[float, WAYPOINT]], _exactly(3, "a row [t, x, y]"), _Items(3)]


# headings: one angle or one per agent (checked against ANGLE when the group is built)
_ANGLE: dict[str, Any] = {"type": "number", "minimum": limits.ANGLE.ge, "maximum": limits.ANGLE.le,
                          "x-limit": limits.ANGLE.why}  # fmt: skip
_NUMBERS: dict[str, Any] = {"type": "array", "items": _ANGLE, "minItems": 1}
_ALTITUDE: dict[str, Any] = {"type": "number", "exclusiveMinimum": 0,
                             "maximum": limits.LENGTH.le}  # fmt: skip
_ALTITUDES: dict[str, Any] = {"type": "array", "items": _ALTITUDE, "minItems": 1}


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
    # each key's docstring is its description (the reference and `dfswarm schema` show it)
    model_config["use_attribute_docstrings"] = True


class DomainSpec(_Table):
    """``[domain]``: the rectangle Q and the grid the fields are computed on."""

    bounds: Bounds
    """The rectangle Q: [[xmin, xmax], [ymin, ymax]] [length]."""
    spacing: Length
    """Grid cell size (the grid is cell-centred) [length]."""
    # georeferencing (dfswarm.mission.geo): a projected CRS in metres, or a WGS 84 origin
    crs: Name | None = None
    """A projected CRS in metres that pyproj knows (e.g. "EPSG:32632"); bounds are in it."""
    origin: (
        Annotated[list[Annotated[float, Field(ge=-180, le=180)]], _exactly(2, "[lat, lon]")] | None
    ) = None
    """[lat, lon] (WGS 84) of a local tangent plane; bounds are metres east/north of it [deg]."""
    terrain: Annotated[str, Field(min_length=1)] | None = None
    """Aerial missions: the ground's elevation, a .npy (grid rows x columns, row 0 at the top)
    or a GeoTIFF on a map; the agents' altitudes are heights above it [length]."""


# --------------------------------------------------------------------------- plug-in tables
def field_type(p: Param) -> Any:
    """The pydantic type of one declared parameter in a file (optional: absent = default)."""
    b = p.bounds
    if p.kind is bool:
        t: Any = bool
    elif p.kind is str:
        t = Literal[b.choices] if b.choices else Annotated[str, Field(min_length=1)]
    elif b.why and b.le is not None:  # a bound with its reason, refused as the file's own
        t = Annotated[p.kind, Field(gt=b.gt, ge=b.ge, lt=b.lt), Limit(le=b.le, why=b.why)]
    else:
        t = Annotated[p.kind, Field(gt=b.gt, ge=b.ge, lt=b.lt, le=b.le)]
    return t | None


def params_model(title: str, params: tuple[Param, ...]) -> type[BaseModel]:
    """A strict pydantic model whose fields are the declared ``params`` (each optional)."""
    try:
        return _params_model(title, params)
    except TypeError:  # a parameter with an unhashable default: not cached
        return _params_model.__wrapped__(title, params)


@functools.lru_cache(maxsize=256)
def _params_model(title: str, params: tuple[Param, ...]) -> type[BaseModel]:
    fields: dict[str, Any] = {p.name: (field_type(p), None) for p in params}
    config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
    return create_model(title, __config__=config, **fields)


def gains_model() -> type[BaseModel]:
    """Every registered law's gains: the ``[controller]`` keys besides ``law``."""
    from ..sim.laws import gain_params

    return params_model("controller", tuple(gain_params().values()))


def _registered(registry: Registry, value: str) -> str:
    if value not in registry:
        raise PydanticCustomError("literal_error", "unknown name", {"expected": registry.listing()})
    return value


class FootprintSpec(_Table):
    """``[footprints.NAME]``: ``shape`` names a registered footprint shape
    (:data:`dfswarm.core.footprints.FOOTPRINTS`); the other keys are that shape's parameters
    (:meth:`params`, checked by the builder)."""

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)
    shape: Name
    """The DF's form: a registered shape (built in: gaussian, Eq. 19; disk with an edge ramp;
    raster, Eq. 22)."""

    @field_validator("shape")
    @classmethod
    def _shape(cls, v: str) -> str:
        from ..core.footprints import FOOTPRINTS

        return _registered(FOOTPRINTS, v)

    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class ControllerSpec(_Table):
    """``[controller]``: ``law`` names a registered law (:data:`dfswarm.sim.laws.LAWS`); the
    other keys are gains of the registered laws, each law reading its own (:meth:`gains`)."""

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)
    law: Name | None = None
    """The control law: a registered law (built in: gradient, Eq. 8; potential, Eq. 15;
    switching, Eq. 16; the baselines lloyd, assignment, ergodic)."""

    @field_validator("law")
    @classmethod
    def _law(cls, v: str | None) -> str | None:
        from ..sim.laws import LAWS

        return None if v is None else _registered(LAWS, v)

    @model_validator(mode="wrap")
    @classmethod
    def _gains(cls, data: Any, handler: ModelWrapValidatorHandler[Any]) -> Any:
        if isinstance(data, Mapping):  # the keys that are not this model's own are gains
            gains_model().model_validate({k: v for k, v in data.items()
                                          if k not in cls.model_fields})  # fmt: skip
        return handler(data)

    def gains(self) -> dict[str, Any]:
        """The gains the table gives (key → value)."""
        return dict(self.model_extra or {})


class VehicleSpec(_Table):
    """``[agents.vehicle]``: ``model`` names a registered vehicle model
    (:data:`dfswarm.sim.dynamics.VEHICLES`); the other keys are its limits (:meth:`params`,
    checked by the builder)."""

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)
    model: Name = "single_integrator"
    """The vehicle: a registered model (built in: single_integrator ṗ = u, the paper's;
    unicycle; double_integrator). Every model also takes the vertical limits min_altitude,
    max_altitude and max_climb_rate (groups with altitudes)."""

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        from ..sim.dynamics import VEHICLES

        return _registered(VEHICLES, v)

    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class ExportSpec(_Table):
    """``[agents.export]``: how the group's tracks become vehicle plans (dfswarm.output.export)."""

    altitude: NonNegativeLength | None = None
    """Altitude above home of the plans, when the run has no altitude of its own [m]."""
    speed: Speed | None = None
    """Speed the vehicles fly the plan at [m/s]."""
    tolerance: Length | None = None
    """The waypoints stay this close to the track [m]."""
    finish: Literal["land", "return"] | None = None
    """The plan's last item: land where the track ends, or return to launch."""


# a georeferenced table's points as [lon, lat] (rows [t, lon, lat] for waypoints): checked and
# turned into the mission's metres by dfswarm.mission.geo before anything is built
LonLat = Annotated[list[Any], Field(min_length=1)]


class AgentSpec(_Table):
    """``[[agents]]``: a group of agents with the same footprints, limits and law."""

    footprint: Name | None = None
    """Single task: the name of this group's footprint (a key of [footprints])."""
    tasks: dict[Name, Name] | None = None
    """Several tasks: task name → this group's footprint for that task."""
    primary: Name | None = None
    """The one task this group moves for (its DFs still count in every task it serves)."""
    weights: dict[Name, Weight] | None = None
    """Task name → weight ω_ik of that task in this group's command (default: the tasks'
    weights)."""
    positions: Points | None = None
    """Initial positions, one [x, y] per agent (required unless lonlat is given) [length]."""
    lonlat: LonLat | None = None
    """On a map: initial positions as [lon, lat] (WGS 84) instead of positions [deg]."""
    headings: Any = Field(None, json_schema_extra={"anyOf": [_ANGLE, _NUMBERS]})
    # a number or one per agent: checked when the group is built
    """Initial heading: one number for the group or one per agent (default 0) [rad]."""
    max_speed: Speed | None = None
    """Speed limit of this group's single integrators (omitted: none) [length/s]."""
    name: Annotated[str, Field(max_length=MAX_NAME)] = ""
    """A name for the group, used in outputs."""
    controller: ControllerSpec | None = None
    """This group's own law and gains (the keys of [controller]); unset keys fall back to the
    mission's."""
    vehicle: VehicleSpec | None = None
    """This group's vehicle model and its limits (default: the single integrator)."""
    altitudes: Any = Field(None, json_schema_extra={"anyOf": [_ALTITUDE, _ALTITUDES]})
    # a number or one per agent: checked when the group is built
    """Initial altitudes above take-off (above the ground with [domain] terrain), one number or
    one per agent: the agents choose their altitude (omitted: a planar group) [length]."""
    altitude_gain: Gain | None = None
    """Gain of the altitude descent ż = −gain ∂J/∂z (default: the law's gradient gain α)."""
    export: ExportSpec | None = None
    """How this group's tracks become vehicle plans (dfswarm export)."""


class TargetSpec(_Table):
    """``[[targets]]``: point targets, each a footprint of demand in D* (Eq. 17)."""

    footprint: Name
    """The name of the target's DF (a key of [footprints]): the desired DF is a sum of footprints
    (Eq. 17)."""
    positions: Points | None = None
    """Fixed target positions, one [x, y] per target [length]."""
    velocity: Velocity | None = None
    """Constant velocity [vx, vy] of every target of this group from t = 0 [length/s]."""
    waypoints: Annotated[list[Waypoint], Field(min_length=1)] | None = None
    """A moving target: rows [t, x, y], linearly interpolated (instead of positions)."""
    heading: Angle = 0.0
    """The targets' heading, for oriented footprints [rad]."""
    appear: Time | None = None
    """Time at which the targets appear (omitted: from the start) [s]."""
    vanish: Time | None = None
    """Time at which the targets vanish (omitted: never) [s]."""
    lonlat: LonLat | None = None
    """On a map: positions as [lon, lat], or waypoints as rows [t, lon, lat] [deg]."""


class RegionSpec(_Table):
    """``[[regions]]``: a region of demand in D* (a disk, a polygon or a raster)."""

    shape: Literal["disk", "polygon", "raster"]
    """The region's form: a disk, a polygon, or a raster image over the domain."""
    center: Point | None = None
    """Disk: the centre [x, y] (required) [length]."""
    radius: Length | None = None
    """Disk: the radius (required) [length]."""
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None
    """Polygon: at least three [x, y] points of a simple polygon (required) [length]."""
    file: Name | None = None
    """Raster: a .npy array or greyscale PNG stretched over the domain or over bounds (required)."""
    bounds: Bounds | None = None
    """Raster: [[xmin, xmax], [ymin, ymax]] the image covers (default: the domain) [length]."""
    level: NonNegativeLevel = 1.0
    """The desired DF's value inside the region (a raster: the factor on its values)."""
    appear: Time | None = None
    """Time at which the region appears (omitted: from the start) [s]."""
    vanish: Time | None = None
    """Time at which the region vanishes (omitted: never) [s]."""
    lonlat: LonLat | None = None
    """On a map: a disk's center as [lon, lat], or a polygon's vertices as [lon, lat] rows [deg]."""
    # a GeoTIFF region in a georeferenced mission (dfswarm.mission.geo_files)
    band: Annotated[int, Field(ge=1), INDEX] | None = None
    """GeoTIFF: the band to read (default 1)."""
    resampling: Literal["nearest", "bilinear", "cubic", "average", "max", "min"] | None = None
    """GeoTIFF: how it is resampled onto the mission grid (default bilinear)."""
    scale: Annotated[float, Field(ge=0), LEVEL] | None = None
    """GeoTIFF: a factor on its values (after nodata → 0)."""


class TaskSettings(_Table):
    """``[task]``: the settings of a single-task mission."""

    name: Name = "task"
    """The task's name, used by [[agents]] tasks, primary and weights."""
    weight: Weight = 1.0
    """Weight w_k of the task in the mission cost J = Σ w_k J_k."""
    penalty_power: Annotated[float, Field(gt=1), POWER] = 2.0
    """Exponent p of the penalty f(t) = max(0, t)^p in the cost (Eq. 7)."""
    sigma: Any = Field(
        default=1.0,
        json_schema_extra={
            "anyOf": [
                {
                    "type": "number",
                    "minimum": 0,
                    "maximum": limits.LEVEL.le,
                    "x-limit": limits.LEVEL.why,
                },
                {"type": "string", "minLength": 1},
            ]
        },
    )
    # a number >= 0 or an image file: checked when the task is built
    """Weighting σ of the cost over Q (Eq. 7): a number ≥ 0 or a greyscale image file over the
    domain."""


class TaskSpec(TaskSettings):
    """``[[tasks]]``: one task of several, with its own targets and regions."""

    name: Name
    """The task's name (required), used by [[agents]] tasks, primary and weights."""
    targets: list[TargetSpec] = []
    """The task's point targets (the keys of [[targets]])."""
    regions: list[RegionSpec] = []
    """The task's demand regions (the keys of [[regions]])."""


class SimulationSpec(_Table):
    """``[simulation]``: time step, duration and recording."""

    dt: PositiveDuration = 0.05
    """Time step [s]."""
    duration: Duration = 40.0
    """Simulated time [s]."""
    stop_tolerance: Annotated[float, Field(ge=0), COST] | None = None
    """Stop once the cost J is at most this (omitted: run for the whole duration)."""
    record_every: Steps = 1
    """Keep every n-th step in the recording [steps]."""


class ReassignSpec(_Table):
    """``[events.reassign]``: agents that change their tasks or footprint."""

    agents: Annotated[list[Index], Field(min_length=1)]
    """Agent indices, in file order (agents added by events follow)."""
    tasks: dict[Name, Name] | None = None
    """Several tasks: the agents' new task name → footprint map."""
    footprint: Name | None = None
    """Single task: the agents' new footprint."""
    primary: Name | None = None
    """The agents' new primary task."""


class EventSpec(_Table):
    """``[[events]]``: losses, reinforcements and reassignments at a given time."""

    time: Time
    """When the event happens (within [0, duration]) [s]."""
    lose: list[Index] = []
    """Agent indices lost at that time, in file order (agents added by events follow)."""
    add: AgentSpec | None = None
    """A group of agents that joins at that time (the keys of [[agents]])."""
    reassign: ReassignSpec | None = None
    """Agents that change their tasks or footprint at that time."""


class LossesSpec(_Table):
    """``[losses]``: random agent losses at a constant rate, seeded."""

    rate: Annotated[float, Field(ge=0), RATE]
    """Probability per agent per second that an agent is lost [1/s]."""
    seed: Seed = 0
    """Seed of the random losses (the same seed, the same losses)."""
    start: Duration = 0.0
    """Time from which agents may be lost [s]."""


class SafetySpec(_Table):
    """``[safety]``: the separation the filter keeps and how it reports agents it holds."""

    min_separation: Length | None = None
    """No two agents ever closer than this (omitted: keep-out zones only) [length]."""
    decay: Annotated[float, Field(gt=0, le=1)] = 0.5  # CBF rate: h' >= (1 - decay) h per step
    """Barrier rate γ of the filter: h(next) ≥ (1 − γ) h(now), in (0, 1]."""
    hold_time: PositiveDuration = 5.0  # s: an agent held still this long is reported (deadlock)
    """Agents the filter holds still this long are reported as deadlocked [s]."""
    filter: Name = "cbf"  # a registered safety filter (dfswarm.sim.safety.SAFETY_FILTERS)
    """The safety filter: a registered one (built in: cbf, a control-barrier-function QP)."""
    vertical_separation: Length | None = None
    """Altitude missions: agents this far apart vertically need not be min_separation apart
    horizontally (omitted: horizontal separation at any altitude) [length]."""

    @field_validator("filter")
    @classmethod
    def _filter(cls, v: str) -> str:
        from ..sim.safety import SAFETY_FILTERS

        return _registered(SAFETY_FILTERS, v)


class ObstacleSpec(_Table):
    """``[[obstacles]]``: a keep-out zone (no agent may enter; footprints still see into it)."""

    shape: Literal["disk", "polygon"]
    """The zone's form: a disk or a simple polygon."""
    center: Point | None = None
    """Disk: the centre [x, y] (required) [length]."""
    radius: Length | None = None
    """Disk: the radius (required) [length]."""
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None
    """Polygon: at least three [x, y] points; edges may not cross (required) [length]."""
    lonlat: LonLat | None = None
    """On a map: a disk's center as [lon, lat], or a polygon's vertices as [lon, lat] rows [deg]."""


class LayerSpec(_Table):
    """``[[layers]]``: a GIS vector file whose features become zones, regions or targets."""

    file: Name
    """A GeoJSON, GeoPackage or Shapefile, in any CRS (read with pyogrio)."""
    role: Literal["obstacle", "demand", "targets"]
    """What its features become: keep-out zones (polygons), demand regions (polygons) or targets
    (points)."""
    layer: Name | None = None
    """Which layer of a multi-layer file (GeoPackage)."""
    where: Name | None = None
    """An OGR SQL condition on the features' properties, e.g. "kind = 'school'"."""
    crs: Name | None = None
    """The file's CRS, for a file that states none."""
    level: NonNegativeLevel | Name | None = None
    """Demand: the desired DF's value inside, a number or the name of a numeric property."""
    footprint: Name | None = None
    """Targets: the name of the targets' DF (a key of [footprints])."""
    task: Name | None = None
    """Demand and targets, in a file with several tasks: the task they belong to."""


class CommunicationSpec(_Table):
    """``[communication]``: what each agent knows, and over which graph it learns it."""

    knowledge: Name = "global"  # a registered knowledge model (dfswarm.sim.information)
    """What each agent acts on: the true error (global), its one-hop neighbours' poses (neighbors),
    relayed tables (gossip), or another registered knowledge model."""
    range: NonNegativeLength | None = None  # length units; omitted: everyone hears everyone
    """Disk graph: i hears j when |p_i − p_j| ≤ range (omitted: unlimited) [length]."""
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability a message is dropped
    """Probability that one message on one link is dropped."""
    delay: Annotated[int, Field(ge=0), COUNT] = 0  # steps
    """Steps a message takes [steps]."""
    period: Steps = 1  # steps between broadcasts
    """An agent broadcasts every period steps [steps]."""
    max_age: Duration | None = None  # s; omitted: never forgotten
    """An entry older than this is forgotten (omitted: never) [s]."""
    seed: Seed = 0
    """Seed of the message losses."""
    accuracy: Annotated[float, Field(ge=0), ACCURACY] = 0.0
    """Neighbors and gossip: 0 is exact; a fraction such as 0.02 lets each agent's potential-field
    correction err by about that much, computed on a coarser grid away from the agent."""

    @field_validator("knowledge")
    @classmethod
    def _knowledge(cls, v: str) -> str:
        from ..sim.information import KNOWLEDGE

        return _registered(KNOWLEDGE, v)


class ScenarioSpec(_Table):
    """A whole scenario file: the top-level keys and tables."""

    name: Name | None = None
    """The mission's name, used in outputs (default: the file's name)."""
    description: str = ""
    """Free text; its first line is shown by dfswarm list."""
    domain: DomainSpec
    """The rectangle Q and its grid."""
    footprints: dict[Name, FootprintSpec]
    """Descriptor functions by name; agents and targets refer to them."""
    agents: Annotated[list[AgentSpec], Field(min_length=1)]
    """Agent groups, one table each (at least one)."""
    targets: list[TargetSpec] | None = None
    """The single task's point targets (Eq. 17); several tasks: [[tasks]]."""
    regions: list[RegionSpec] | None = None
    """The single task's demand regions; D* is the sum of every target and region."""
    task: TaskSettings | None = None
    """The single task's settings: name, weight, penalty and weighting σ."""
    tasks: Annotated[list[TaskSpec], Field(min_length=1)] | None = None
    """Several tasks, each with its own targets, regions and settings (instead of targets, regions
    and task)."""
    controller: ControllerSpec = ControllerSpec()
    """The mission's control law and gains (a group's own [agents.controller] overrides them)."""
    simulation: SimulationSpec = SimulationSpec()
    """Time step, duration and recording."""
    events: list[EventSpec] = []
    """Scheduled losses, reinforcements and reassignments."""
    losses: LossesSpec | None = None
    """Random agent losses, seeded and reproducible."""
    safety: SafetySpec | None = None
    """The safety filter's separation between agents (a control-barrier-function QP)."""
    obstacles: list[ObstacleSpec] = []
    """Keep-out zones no agent may enter (footprints still see into them)."""
    layers: list[LayerSpec] = []
    """GIS vector layers whose features become keep-out zones, demand regions or targets."""

    communication: CommunicationSpec | None = None
    """What each agent knows: global knowledge or a lossy communication graph."""


_REGION_KEYS = {
    "disk": ("center", "radius"),
    "polygon": ("vertices",),
    "raster": ("file", "bounds", "band", "resampling", "scale"),
}
_REGION_COMMON = ("level", "appear", "vanish")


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
