"""The JSON Schema of scenario files, exported from the pydantic models of :mod:`.spec`.

Editors use it for completion, hover text and inline errors while a mission is written (Even
Better TOML and taplo read a ``#:schema`` line or a taplo configuration), and the file reference
(``docs/reference/mission.md``) is generated from it. It is the models' own schema made fit for
TOML files, with nothing written twice:

* TOML has no null: ``X | None`` keys become plain ``X`` (omitting the key is the ``None``);
* the effective defaults of keys left ``None`` in the schema are read from the laws' and the
  vehicles' own dataclasses (``alpha = 1`` is :class:`~dfswarm.sim.laws.GradientLaw`'s);
* the keys each footprint shape, region shape and vehicle model takes (and those it needs) come
  from the tables the builder checks them with, as ``if``/``then`` conditions.

What needs the whole file (names that exist, points inside the domain, events within the run)
is only checked by ``dfswarm validate``; the schema accepts every file the loader accepts.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

from . import spec

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def tidy_schema(schema: dict[str, Any], title: str, description: str) -> dict[str, Any]:
    """A pydantic model's JSON Schema made fit for TOML files (a new dict; see the module).

    Null branches are dropped, descriptions joined into one line (RST ````x```` as ```x```),
    generated titles removed; ``title`` and ``description`` describe the whole file.
    """
    out = copy.deepcopy(schema)
    _walk(out)
    out.pop("title", None)
    return {"$schema": SCHEMA_DIALECT, "title": title, "description": description, **out}


def _walk(node: Any) -> None:
    if isinstance(node, list):
        for item in node:
            _walk(item)
        return
    if not isinstance(node, dict):
        return
    if "anyOf" in node:
        kept = [b for b in node["anyOf"] if b != {"type": "null"}]
        if len(kept) == 1:
            del node["anyOf"]
            node.update({k: v for k, v in kept[0].items() if k not in node})
        else:
            node["anyOf"] = kept
    if node.get("default", 0) is None or isinstance(node.get("default"), dict):
        del node["default"]  # no null in TOML; a table's defaults are its keys' own
    if isinstance(node.get("description"), str):
        node["description"] = " ".join(node["description"].replace("``", "`").split())
    props = node.get("properties")
    if isinstance(props, dict):
        for p in props.values():
            if isinstance(p, dict):
                p.pop("title", None)
    for key, value in node.items():
        if key != "properties":
            _walk(value)
        else:
            for p in value.values():
                _walk(p)


def _dataclass_defaults(*classes: type) -> dict[str, Any]:
    """Field name -> default of the given dataclasses (the first class that has one wins)."""
    out: dict[str, Any] = {}
    for cls in classes:
        for f in dataclasses.fields(cls):
            if f.name not in out and f.default is not dataclasses.MISSING and f.default is not None:
                out[f.name] = f.default
    return out


def _set_defaults(definition: dict[str, Any], defaults: dict[str, Any]) -> None:
    for key, prop in definition["properties"].items():
        if key in defaults and "default" not in prop:
            prop["default"] = defaults[key]


def _shape_conditions(
    discriminator: str,
    keys: dict[str, tuple[str, ...]],
    required: dict[str, tuple[str, ...]] | None = None,
    common: tuple[str, ...] = (),
    default: str | None = None,
) -> list[dict[str, Any]]:
    """``if {discriminator: value} then {only these keys, these required}``, one per value."""
    out = []
    for value, allowed in keys.items():
        cond: dict[str, Any] = {"properties": {discriminator: {"const": value}}}
        if value != default:
            cond["required"] = [discriminator]
        then: dict[str, Any] = {
            "propertyNames": {"enum": [discriminator, *allowed, *common]},
        }
        if required and required.get(value):
            then["required"] = list(required[value])
        out.append({"if": cond, "then": then})
    return out


def mission_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file, as ``dfswarm schema`` writes it."""
    from ..sim import dynamics
    from ..sim.laws import (
        AssignmentLaw,
        ErgodicLaw,
        GradientLaw,
        LloydLaw,
        PotentialLaw,
        SwitchingLaw,
    )

    raw = spec.ScenarioSpec.model_json_schema()
    out = tidy_schema(
        raw,
        "dfswarm mission file",
        "A dfswarm scenario (mission) file (the reference: docs/reference/mission.md). Names, "
        "points inside the domain and event times are checked by `dfswarm validate` only.",
    )
    defs = out["$defs"]
    laws = (GradientLaw, PotentialLaw, SwitchingLaw, LloydLaw, AssignmentLaw, ErgodicLaw)
    _set_defaults(defs["ControllerSpec"], {"law": "switching", **_dataclass_defaults(*laws)})
    vehicles = (dynamics.SingleIntegrator, dynamics.Unicycle, dynamics.DoubleIntegrator)
    _set_defaults(defs["VehicleSpec"], _dataclass_defaults(*vehicles))
    defs["FootprintSpec"]["allOf"] = _shape_conditions(
        "shape", spec._FOOTPRINT_KEYS, spec._FOOTPRINT_REQUIRED
    )
    defs["RegionSpec"]["allOf"] = _shape_conditions(
        "shape", spec._REGION_KEYS, common=spec._REGION_COMMON
    )
    # a vehicle's max_speed may come from its group's instead: never required here
    needed = {
        m: tuple(k for k in keys if k != "max_speed") for m, keys in spec._VEHICLE_REQUIRED.items()
    }
    defs["VehicleSpec"]["allOf"] = _shape_conditions(
        "model", spec._VEHICLE_KEYS, needed, default=spec.VehicleSpec.model_fields["model"].default
    )
    # a group's positions in the mission's frame, or as [lon, lat] on a map (dfswarm.mission.geo)
    defs["AgentSpec"]["anyOf"] = [{"required": ["positions"]}, {"required": ["lonlat"]}]
    return out


__all__ = ["mission_json_schema", "tidy_schema"]
