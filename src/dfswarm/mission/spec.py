"""The scenario schema: strict pydantic models of every TOML table.

Every table refuses unknown keys, numbers must be finite and a string is never read as a
number. What needs the whole file (names exist, points in the domain, events within the run)
is checked while building, in :mod:`dfswarm.build`. The format is documented in the README.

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


# --------------------------------------------------------------------------- plug-in tables
def field_type(p: Param) -> Any:
    """The pydantic type of one declared parameter in a file (optional: absent = default)."""
    b = p.bounds
    if p.kind is bool:
        t: Any = bool
    elif p.kind is str:
        t = Literal[b.choices] if b.choices else Annotated[str, Field(min_length=1)]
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

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        from ..sim.dynamics import VEHICLES

        return _registered(VEHICLES, v)

    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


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
    filter: Name = "cbf"  # a registered safety filter (dfswarm.sim.safety.SAFETY_FILTERS)

    @field_validator("filter")
    @classmethod
    def _filter(cls, v: str) -> str:
        from ..sim.safety import SAFETY_FILTERS

        return _registered(SAFETY_FILTERS, v)


class ObstacleSpec(_Table):
    """``[[obstacles]]``: a keep-out zone (no agent may enter; footprints still see into it)."""

    shape: Literal["disk", "polygon"]
    center: Point | None = None
    radius: Positive | None = None
    vertices: Annotated[list[Point], Field(min_length=3)] | None = None


class CommunicationSpec(_Table):
    knowledge: Name = "global"  # a registered knowledge model (dfswarm.sim.information)
    range: NonNegative | None = None  # length units; omitted: everyone hears everyone
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability a message is dropped
    delay: Annotated[int, Field(ge=0)] = 0  # steps
    period: Annotated[int, Field(ge=1)] = 1  # steps between broadcasts
    max_age: NonNegative | None = None  # s; omitted: never forgotten
    seed: Index = 0

    @field_validator("knowledge")
    @classmethod
    def _knowledge(cls, v: str) -> str:
        from ..sim.information import KNOWLEDGE

        return _registered(KNOWLEDGE, v)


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


_REGION_KEYS = {
    "disk": ("center", "radius"),
    "polygon": ("vertices",),
    "raster": ("file", "bounds"),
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
