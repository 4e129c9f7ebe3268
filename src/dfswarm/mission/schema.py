"""The JSON Schema of scenario files, exported from the pydantic models of :mod:`.spec`.

Editors use it for completion, hover text and inline errors while a mission is written (Even
Better TOML and taplo read a ``#:schema`` line or a taplo configuration), and the file reference
(``docs/reference/mission.md``) is generated from it. It is the models' own schema made fit for
TOML files, with nothing written twice:

* TOML has no null: ``X | None`` keys become plain ``X`` (omitting the key is the ``None``);
* the plug-in tables (``[footprints.NAME]``, ``[controller]``, ``[agents.vehicle]``) list the
  parameters their registered shapes, laws and vehicle models declare
  (:mod:`dfswarm.core.params`: type, bounds, default and description, declared once), and the
  keys each footprint shape, region shape and vehicle model takes (and those it needs) are
  ``if``/``then`` conditions.

What needs the whole file (names that exist, points inside the domain, events within the run)
is only checked by ``dfswarm validate``; the schema accepts every file the loader accepts.
"""

from __future__ import annotations

import copy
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


def _param_schema(p: Any) -> dict[str, Any]:
    """One declared plug-in parameter (:class:`dfswarm.core.params.Param`) as a JSON Schema
    property: its type, bounds, default and description."""
    b = p.bounds
    out: dict[str, Any] = {
        "type": {float: "number", int: "integer", bool: "boolean", str: "string",
                 list: "array"}[p.kind]
    }  # fmt: skip
    for key, value in (("exclusiveMinimum", b.gt), ("minimum", b.ge),
                       ("exclusiveMaximum", b.lt), ("maximum", b.le)):  # fmt: skip
        if value is not None:
            out[key] = value
    if b.choices:
        out["enum"] = list(b.choices)
    elif p.kind is str:
        out["minLength"] = 1
    if not p.required and p.default is not None:
        out["default"] = p.default
    if b.doc:
        out["description"] = " ".join(b.doc.split())
    if b.why:
        out["x-limit"] = b.why
    return out


def _plugin_table(
    definition: dict[str, Any], key: str, entries: dict[str, tuple[Any, ...]], default: str | None
) -> None:
    """Fill a plug-in table (``[footprints.NAME]``, ``[agents.vehicle]``): ``key`` names a
    registered entry (``shape``, ``model``), whose declared parameters are the other keys."""
    props = definition.setdefault("properties", {})
    props[key]["enum"] = list(entries)
    props[key].pop("minLength", None)
    docs: dict[str, dict[str, str]] = {}  # key -> entry -> its description there
    for name, params in entries.items():
        for p in params:
            props.setdefault(p.name, _param_schema(p))
            docs.setdefault(p.name, {})[name] = " ".join(p.bounds.doc.split())
    for pname, by_entry in docs.items():  # a key that means something else in another entry
        if len(set(by_entry.values())) > 1:
            props[pname]["description"] = _joined(by_entry)
    definition["additionalProperties"] = False
    keys = {name: tuple(p.name for p in params) for name, params in entries.items()}
    needed = {
        name: tuple(p.name for p in params if p.required and p.name != "max_speed")
        for name, params in entries.items()
    }  # a vehicle's max_speed may come from its group's instead: never required here
    definition["allOf"] = _shape_conditions(key, keys, needed, default=default)


def _joined(by_entry: dict[str, str]) -> str:
    """``"gaussian: Truncation radius. disk: The disk's radius [length]."``: one description
    per entry, the unit once at the end where they share it."""
    from .reference import split_unit

    parts = [split_unit(doc) for doc in by_entry.values()]
    units = {u for _, u in parts}
    unit = units.pop() if len(units) == 1 else ""
    text = " ".join(
        f"{name}: {doc if unit else doc_with}"
        for name, (doc, _), doc_with in zip(by_entry, parts, by_entry.values(), strict=True)
    )
    return f"{text[:-1] if text.endswith('.') else text} [{unit}]." if unit else text


def mission_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file, as ``dfswarm schema`` writes it.

    The plug-in tables follow the registries: the footprint shapes, vehicle models and laws
    registered when it is called (a user's registered shape is in it too)."""
    from ..core.footprints import FOOTPRINTS
    from ..core.params import params_of
    from ..sim.altitude import ALTITUDE_PARAMS
    from ..sim.dynamics import VEHICLES
    from ..sim.laws import LAWS, gain_params

    raw = spec.ScenarioSpec.model_json_schema()
    out = tidy_schema(
        raw,
        "dfswarm mission file",
        "A dfswarm scenario (mission) file (the reference: docs/reference/mission.md). Names, "
        "points inside the domain and event times are checked by `dfswarm validate` only.",
    )
    defs = out["$defs"]
    _plugin_table(
        defs["FootprintSpec"], "shape", {n: shape.params for n, shape in FOOTPRINTS.items()}, None
    )
    _plugin_table(
        defs["VehicleSpec"],
        "model",
        {n: (*params_of(cls), *ALTITUDE_PARAMS) for n, cls in VEHICLES.items()},
        spec.VehicleSpec.model_fields["model"].default,
    )
    ctl = defs["ControllerSpec"]
    ctl["properties"]["law"]["enum"] = list(LAWS.names())
    ctl["properties"]["law"].pop("minLength", None)
    ctl["properties"]["law"]["default"] = "switching"
    for name, prm in gain_params().items():
        ctl["properties"][name] = _param_schema(prm)
    ctl["additionalProperties"] = False
    defs["RegionSpec"]["allOf"] = _shape_conditions(
        "shape", spec._REGION_KEYS, common=spec._REGION_COMMON
    )
    # a group's positions in the mission's frame, or as [lon, lat] on a map (dfswarm.mission.geo)
    defs["AgentSpec"]["anyOf"] = [{"required": ["positions"]}, {"required": ["lonlat"]}]
    return out


__all__ = ["mission_json_schema", "tidy_schema"]
