"""Scenario files (TOML): loading, one-line errors and the bundled scenarios.

Loading is two stages: the pydantic models of :mod:`dfswarm.spec` check structure and types,
then :mod:`dfswarm.build` checks what needs the whole file (names exist, points lie in the
domain, events fall within the run, lost agents exist and have joined, every task is served)
while it builds the :mod:`dfswarm.scenario` objects. Any problem raises
:class:`ScenarioError` with exactly one line naming the file, the key path and the problem::

    mission.toml: footprints.sensor.sigma: must be > 0 (got -1.0)

The format itself is documented in docs/tutorials/first-mission.md and docs/reference/mission.md.
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..core.registry import load_entry_points
from ..sim.scenario import Scenario
from .build import Builder
from .build_files import file_kind
from .spec import Invalid, ScenarioSpec, _problem, key_path


class ScenarioError(ValueError):
    """A scenario that cannot be used: one line naming the file, the key and the problem.

    ``file``, ``key`` and ``problem`` hold the three parts (``key`` may be empty).
    """

    def __init__(self, file: str, key: str = "", problem: str = "") -> None:
        self.file, self.key = file, key
        self.problem = " ".join(str(problem).split())  # one line, whatever the cause said
        parts = [p for p in (file, key, self.problem) if p]
        super().__init__(": ".join(parts))


# --------------------------------------------------------------------------- entry points
def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped with dfswarm (stems of ``scenarios/*.toml``)."""
    folder = resources.files("dfswarm").joinpath("scenarios")
    if not folder.is_dir():
        return []
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def bundled_path(name: str) -> Path:
    """Path of the bundled scenario ``name``; ScenarioError if there is none of that name."""
    if name in bundled_scenarios():
        return Path(str(resources.files("dfswarm").joinpath("scenarios", f"{name}.toml")))
    raise ScenarioError("", "", _not_found(name))


def bundled_description(name: str) -> str:
    """The first line of a bundled scenario's ``description`` (read without building it: the
    tests check that every bundled scenario loads)."""
    with bundled_path(name).open("rb") as f:
        text = str(tomllib.load(f).get("description", "")).strip()
    return text.splitlines()[0] if text else ""


def data_files(data: Mapping[str, Any]) -> list[str]:
    """The relative file names a parsed scenario reads (the terrain, rasters of footprints and
    regions, σ images), in file order, each once; absolute names are left out (they travel by
    themselves)."""
    names: list[str] = []

    def add(value: Any) -> None:
        if isinstance(value, str) and value and not Path(value).expanduser().is_absolute():
            if value not in names:
                names.append(value)

    def tables(value: Any) -> list[Mapping[str, Any]]:
        return [t for t in value if isinstance(t, Mapping)] if isinstance(value, list) else []

    domain = data.get("domain")
    if isinstance(domain, Mapping):
        add(domain.get("terrain"))
    footprints = data.get("footprints")
    for fp in footprints.values() if isinstance(footprints, Mapping) else ():
        if isinstance(fp, Mapping):
            add(fp.get("file"))
    tasks = [data, *tables(data.get("tasks"))]
    for task in tasks:
        for region in tables(task.get("regions")):
            add(region.get("file"))
    for settings in [data.get("task"), *tables(data.get("tasks"))]:
        if isinstance(settings, Mapping):
            add(settings.get("sigma"))
    for layer in tables(data.get("layers")):  # GIS layers (a GeoTIFF region is a region file)
        add(layer.get("file"))
    return names


def _not_found(source: str) -> str:
    names = bundled_scenarios()
    return (
        f"no such scenario file or bundled scenario: {source!r} "
        f"(bundled: {', '.join(names) if names else 'none'})"
    )


def scenario_path(source: str | os.PathLike) -> Path:
    """The TOML file ``source`` names: a path to a file, else a bundled scenario's name (a file
    of that name wins); :class:`ScenarioError` if it is neither."""
    path = Path(source)
    if path.is_file():
        return path
    if isinstance(source, str) and source in bundled_scenarios():
        return bundled_path(source)
    if path.exists():
        raise ScenarioError(str(source), "", f"not a regular file ({file_kind(path)})")
    raise ScenarioError("", "", _not_found(str(source)))


def resolve_scenario(source: str | os.PathLike | Scenario) -> Scenario:
    """The one way every entry point turns what a user names into a :class:`Scenario`: a
    Scenario is itself, anything else is loaded by :func:`load_scenario`."""
    if isinstance(source, Scenario):
        return source
    if not isinstance(source, str | os.PathLike):
        raise TypeError(f"scenario: expected a name, a path or a Scenario (got {source!r})")
    return load_scenario(source)


def load_scenario(source: str | os.PathLike) -> Scenario:
    """Load a scenario from a TOML file or by the name of a bundled scenario.

    Relative file names inside the file (raster footprints and regions, σ images) are read
    relative to the scenario file. Raises :class:`ScenarioError` for any bad input.
    """
    path = scenario_path(source)
    label = str(source) if Path(source).is_file() else str(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(
                label, "", f"too large for a scenario file: {size:,} bytes (at most "
                f"{MAX_FILE_BYTES:,}; put large arrays in .npy files it names)"
            )  # fmt: skip
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        data = tomllib.loads(raw.decode("utf-8").removeprefix("\ufeff"))  # a BOM is no statement
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(label, exc) from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise ScenarioError(label, "", f"nested more than {MAX_DEPTH} levels deep") from None
    except UnicodeDecodeError:
        raise ScenarioError(label, "", "not a UTF-8 text file") from None
    except OSError as exc:
        raise ScenarioError(label, "", f"cannot read the file ({exc.strerror or exc})") from None
    return scenario_from_dict(data, source=label, base_dir=path.resolve().parent)


def _toml_error(label: str, exc: tomllib.TOMLDecodeError) -> ScenarioError:
    msg = str(exc)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
    if m:
        where = f"line {m.group(1)}, column {m.group(2)}"
        msg = msg[: m.start()]
    else:
        m = re.search(r"\s*\(at end of document\)\s*$", msg)
        where = "end of file" if m else ""
        msg = msg[: m.start()] if m else msg
    return ScenarioError(label, where, f"invalid TOML ({msg})")


def scenario_from_dict(
    data: Mapping[str, Any],
    source: str = "<dict>",
    base_dir: str | os.PathLike | None = None,
) -> Scenario:
    """Validate a parsed TOML document (a dict) and build its :class:`Scenario`.

    ``source`` names the file in error messages and becomes ``Scenario.source``; relative file
    names are resolved against ``base_dir`` (default: the current directory).
    """
    try:
        load_entry_points()  # installed plug-ins register their shapes, laws, ... first
    except ValueError as exc:
        raise ScenarioError(source, "", str(exc)) from None
    where = _too_deep(data)
    if where is not None:
        raise ScenarioError(source, key_path(where), f"nested more than {MAX_DEPTH} levels deep")
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        err = _first_error(exc.errors(include_url=False))
        problem = _problem(err)
        if err["type"] == "extra_forbidden":
            problem += _did_you_mean(err["loc"][-1])
        loc = tuple(err["loc"])
        if loc and loc[-1] == "[key]":  # pydantic's mark for a table's key: the name itself
            loc, problem = loc[:-1], f"the name {problem}"
        raise ScenarioError(source, key_path(loc), problem) from None
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    try:
        return Builder(spec, source, base).build()
    except Invalid as exc:
        raise ScenarioError(source, key_path(exc.loc), exc.problem) from None
    except ValueError as exc:  # a constructor's own check that the schema did not foresee
        raise ScenarioError(source, "", str(exc)) from None


MAX_DEPTH = 32  # tables and lists inside each other: a scenario needs about 6
MAX_FILE_BYTES = 64 * 1024 * 1024  # 64 MiB of TOML: about two million agents' positions


def _too_deep(data: Any) -> tuple | None:
    """The key path of the first value nested deeper than MAX_DEPTH, else None (iterative:
    a deep file must not exhaust the stack here either)."""
    stack: list[tuple[Any, tuple]] = [(data, ())]
    while stack:
        value, loc = stack.pop()
        if len(loc) > MAX_DEPTH:
            return loc[:MAX_DEPTH]
        if isinstance(value, Mapping):
            stack.extend((v, (*loc, str(k))) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, (*loc, i)) for i, v in enumerate(value))
    return None


def _first_error(errors: list[Any]) -> Any:
    """The error to report: a misspelt key first (it often explains a "missing" one)."""
    for err in errors:
        if err["type"] == "extra_forbidden":
            return err
    return errors[0]


def _known_keys() -> set[str]:
    from . import spec as _spec
    from .plugins import plugin_keys

    keys: set[str] = plugin_keys()
    for obj in vars(_spec).values():
        if isinstance(obj, type) and issubclass(obj, _spec._Table):
            keys.update(obj.model_fields)
    return keys


def _did_you_mean(key: Any) -> str:
    import difflib

    close = difflib.get_close_matches(str(key), sorted(_known_keys()), n=1, cutoff=0.75)
    return f" {key!r} (did you mean {close[0]!r}?)" if close else f" {key!r}"


__all__ = [
    "ScenarioError",
    "ScenarioSpec",
    "bundled_path",
    "bundled_scenarios",
    "data_files",
    "key_path",
    "load_scenario",
    "resolve_scenario",
    "scenario_from_dict",
    "scenario_path",
]
