"""The live API's payloads: strict pydantic models (the scenario schema's rules and messages)
and :func:`parse`, which turns the first problem into one line, ``where: key: problem``."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ...mission.spec import AgentSpec, ControllerSpec, Name, Point, _problem, key_path

MAX_AGENTS = 1000  # the whole swarm, added agents included
MAX_POINTS = 200  # points of one brush stroke or one add-agents call
MAX_LEVEL = 100.0  # brush level
MAX_SPEED = 1000.0  # steps per second


class LiveError(ValueError):
    """A refused API payload or edit: one line, ``field: problem``."""


# --------------------------------------------------------------------------- payloads
class _Payload(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


TaskRef = str | Annotated[int, Field(ge=0)]
Index = Annotated[int, Field(ge=0)]


class TargetEdit(_Payload):
    op: Literal["move", "add", "remove"]
    task: TaskRef = 0
    index: Index | None = None
    position: Point | None = None
    footprint: Name | None = None


class RegionEdit(_Payload):
    op: Literal["paint", "erase", "add", "remove"]
    task: TaskRef = 0
    points: Annotated[list[Point], Field(min_length=1, max_length=MAX_POINTS)] | None = None
    radius: Annotated[float, Field(gt=0)] | None = None
    level: Annotated[float, Field(gt=0, le=MAX_LEVEL)] = 0.5
    shape: Literal["disk", "polygon"] = "disk"
    center: Point | None = None
    vertices: Annotated[list[Point], Field(min_length=3, max_length=MAX_POINTS)] | None = None
    index: Index | None = None


class AddAgents(AgentSpec):
    op: Literal["add"]
    positions: Annotated[list[Point], Field(min_length=1, max_length=MAX_POINTS)]


class LoseAgents(_Payload):
    op: Literal["lose"]
    agents: Annotated[list[Index], Field(min_length=1, max_length=MAX_AGENTS)]


class LawEdit(ControllerSpec):
    group: Index | None = None


class RunControl(_Payload):
    action: Literal["pause", "resume", "step", "speed"]
    steps: Annotated[int, Field(ge=1, le=1000)] = 1
    speed: Annotated[float, Field(gt=0, le=MAX_SPEED)] | None = None


def parse(model: type[BaseModel], data: Any, where: str) -> Any:
    """Validate ``data`` against ``model``; LiveError ``where: key: problem`` on failure."""
    if not isinstance(data, dict):
        raise LiveError(f"{where}: expected a JSON object")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        key = key_path(tuple(err["loc"]))
        raise LiveError(": ".join(p for p in (where, key, _problem(err)) if p)) from None
