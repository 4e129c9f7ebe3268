"""Georeferenced missions: the domain's CRS, positions in longitude and latitude, map layers.

A ``[domain]`` with ``crs = "EPSG:32632"`` (a projected CRS in metres: bounds in it) or
``origin = [lat, lon]`` (WGS 84: bounds in metres east and north of it, on the local tangent
plane) is *georeferenced*. Its tables may then give points as ``lonlat`` (WGS 84 longitude,
latitude) instead of metres, read GeoTIFF regions and ``[[layers]]`` of vector features
(:mod:`dfswarm.mission.geo_files`). Everything is turned, once and before anything is built,
into the metric spec tables of today: the builder, the simulator and the core never see a CRS.
A mission that uses none of it loads exactly as before (and imports nothing from here's
optional packages: pyproj, rasterio, shapely, pyogrio — ``pip install "dfswarm[geo]"``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from pydantic import BaseModel

from .spec import (
    AgentSpec,
    Invalid,
    Loc,
    ScenarioSpec,
    TargetSpec,
    _show,
)

if TYPE_CHECKING:
    import pyproj


EXTRA = 'pip install "dfswarm[geo]"'
M = TypeVar("M", bound=BaseModel)


def need(module: str, loc: Loc) -> Any:
    """Import an optional geo package, or refuse the key that needs it in one line."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise Invalid(
            loc, f"needs the optional geo packages ({EXTRA}): {module} is missing"
        ) from None


@dataclass
class GeoFrame:
    """The mission's metric frame on the Earth: its CRS and the transforms to and from WGS 84."""

    crs: pyproj.CRS
    label: str  # what the frame is, in words
    given: str | None  # ``[domain] crs`` as the file wrote it
    origin: tuple[float, float] | None  # ``[domain] origin`` (lat, lon)
    _to_metric: Any = field(default=None, repr=False)

    def to_metric(self, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._to_metric is None:
            from pyproj import Transformer

            self._to_metric = Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)
        x, y = self._to_metric.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(x, float), np.asarray(y, float)

    def attrs(self) -> dict[str, Any]:
        """Plain data for the run's files (``Scenario.geo``): what the exporters read back."""
        return {
            "crs": self.given,
            "crs_wkt": self.crs.to_wkt(),
            "origin": list(self.origin) if self.origin is not None else None,
            "frame": self.label,
        }


def uses_geo(spec: ScenarioSpec) -> Loc | None:
    """The first key of ``spec`` that needs a georeferenced domain (None: the file uses none)."""
    if spec.layers:
        return ("layers", 0)
    for loc, table in _position_tables(spec):
        if table.lonlat is not None:
            return (*loc, "lonlat")
    return None


def frame_of(spec: ScenarioSpec) -> GeoFrame | None:
    """The domain's georeference (None when it has none); any problem is an :class:`Invalid`."""
    d = spec.domain
    if d.crs is None and d.origin is None:
        where = uses_geo(spec)
        if where is not None:
            raise Invalid(
                where,
                'needs a georeferenced domain: give [domain] crs = "EPSG:..." (bounds in '
                "that CRS) or origin = [lat, lon] (bounds in metres east/north of it)",
            )
        return None
    if d.crs is not None and d.origin is not None:
        raise Invalid(("domain", "origin"), "give crs or origin, not both")
    pyproj = need("pyproj", ("domain", "crs" if d.crs is not None else "origin"))
    if d.origin is not None:
        lat, lon = d.origin
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0):
            raise Invalid(
                ("domain", "origin"),
                f"expected [lat, lon] in degrees, lat within (-90, 90), lon within [-180, 180] "
                f"(got {_show(d.origin)})",
            )
        # the orthographic projection on the ellipsoid (EPSG method 9840) is the local tangent
        # plane: its (x, y) are the east and north of the topocentric frame at the origin
        crs = pyproj.CRS(
            f"+proj=ortho +lat_0={lat!r} +lon_0={lon!r} +x_0=0 +y_0=0 +datum=WGS84 "
            "+units=m +no_defs +type=crs"
        )
        label = f"local tangent plane at {lat:.6f}, {lon:.6f} (WGS 84), x east, y north, m"
        return GeoFrame(crs, label, None, (float(lat), float(lon)))
    assert d.crs is not None
    try:
        crs = pyproj.CRS.from_user_input(d.crs)
    except pyproj.exceptions.CRSError:
        raise Invalid(
            ("domain", "crs"), f"unknown CRS {d.crs!r} (pyproj does not know it)"
        ) from None
    if crs.is_geographic:
        raise Invalid(("domain", "crs"), _degrees_message(pyproj, crs, d.crs, d.bounds))
    units = {a.unit_name for a in crs.axis_info[:2]}
    if not crs.is_projected or not units <= {"metre", "meter"}:
        raise Invalid(
            ("domain", "crs"),
            f"{d.crs} ({crs.name}) must be a projected CRS in metres "
            f"(its axes are in {', '.join(sorted(units)) or 'no unit'})",
        )
    _check_area(pyproj, crs, d.crs, d.bounds)
    return GeoFrame(crs, f"{d.crs} ({crs.name}), m", d.crs, None)


def _degrees_message(pyproj: Any, crs: Any, given: str, bounds: Sequence[Sequence[float]]) -> str:
    """A geographic CRS is refused, with the UTM zone of the domain's centre to use instead."""
    lon = 0.5 * (bounds[0][0] + bounds[0][1])
    lat = 0.5 * (bounds[1][0] + bounds[1][1])
    hint = "a projected CRS in metres such as the UTM zone of the domain"
    if -180.0 <= lon <= 180.0 and -90.0 < lat < 90.0:
        from pyproj.aoi import AreaOfInterest
        from pyproj.database import query_utm_crs_info

        zones = query_utm_crs_info(
            datum_name="WGS 84", area_of_interest=AreaOfInterest(lon, lat, lon, lat)
        )
        if zones:
            z = zones[0]
            hint = f"{z.auth_name}:{z.code} ({z.name}, the zone of the domain's centre)"
    return (
        f"{given} ({crs.name}) is in degrees, and the mission works in metres: use {hint}, "
        "with bounds in metres, or origin = [lat, lon] with bounds in metres east/north"
    )


def _check_area(pyproj: Any, crs: Any, given: str, bounds: Sequence[Sequence[float]]) -> None:
    """Bounds far outside the CRS's area of use are a mistake (often: degrees, not metres)."""
    area = crs.area_of_use
    if area is None:
        return
    cx, cy = 0.5 * (bounds[0][0] + bounds[0][1]), 0.5 * (bounds[1][0] + bounds[1][1])
    t = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = t.transform(cx, cy)
    margin = 5.0  # degrees: a UTM zone is used a little past its edges
    w, s, e, n = area.bounds
    inside = math.isfinite(lon) and math.isfinite(lat) and s - margin <= lat <= n + margin
    if inside and w <= e:
        inside = w - margin <= lon <= e + margin
    if not inside:
        raise Invalid(
            ("domain", "bounds"),
            f"the domain's centre ({cx:g}, {cy:g}) lies outside where {given} is used "
            f"({area.name.split('.')[0]}): bounds must be in metres of that CRS, not degrees",
        )


# --------------------------------------------------------------------------- lonlat keys
def _position_tables(spec: ScenarioSpec) -> Iterator[tuple[Loc, Any]]:
    """Every table of ``spec`` that may hold ``lonlat``, with its key path."""
    for i, a in enumerate(spec.agents):
        yield ("agents", i), a
    for i, e in enumerate(spec.events):
        if e.add is not None:
            yield ("events", i, "add"), e.add
    for i, t in enumerate(spec.targets or []):
        yield ("targets", i), t
    for i, r in enumerate(spec.regions or []):
        yield ("regions", i), r
    for i, o in enumerate(spec.obstacles):
        yield ("obstacles", i), o
    for k, task in enumerate(spec.tasks or []):
        for i, t in enumerate(task.targets):
            yield ("tasks", k, "targets", i), t
        for i, r in enumerate(task.regions):
            yield ("tasks", k, "regions", i), r


def replaced(model: M, **changes: Any) -> M:
    """A copy of a spec table with keys changed; a key set to None counts as not given."""
    out = model.model_copy(update=changes)
    given = set(out.model_fields_set)
    for key, value in changes.items():
        (given.add if value is not None else given.discard)(key)
    object.__setattr__(out, "__pydantic_fields_set__", given)
    return out


def _lonlat_rows(value: Any, width: int, loc: Loc) -> np.ndarray:
    """``lonlat`` rows as an (n, width) array of finite numbers, lon and lat in range."""
    what = "[lon, lat]" if width == 2 else "[t, lon, lat]"
    rows = []
    for i, row in enumerate(value):
        ok = isinstance(row, list) and len(row) == width
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
        if not ok or not all(math.isfinite(v) for v in row):
            raise Invalid((*loc, i), f"expected a row {what} of finite numbers (got {_show(row)})")
        lon, lat = row[-2], row[-1]
        if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise Invalid(
                (*loc, i),
                f"longitude must lie within [-180, 180] and latitude within [-90, 90] "
                f"(got {_show(row)}: is it [lon, lat]?)",
            )
        rows.append([float(v) for v in row])
    return np.asarray(rows, float).reshape(-1, width)


def _metric(frame: GeoFrame, rows: np.ndarray) -> list[list[float]]:
    x, y = frame.to_metric(rows[:, -2], rows[:, -1])
    out = np.column_stack([rows[:, :-2], x, y])
    return [[float(v) for v in r] for r in out]


def resolve_table(frame: GeoFrame, table: M, loc: Loc) -> M:
    """The table with its ``lonlat`` turned into the metric key it stands for."""
    value = table.lonlat  # type: ignore[attr-defined]
    if value is None:
        return table
    lloc = (*loc, "lonlat")
    if isinstance(table, AgentSpec | TargetSpec):
        width = 2
        if isinstance(table, TargetSpec) and isinstance(value[0], list) and len(value[0]) == 3:
            width = 3  # [t, lon, lat]: waypoints
        key = "positions" if width == 2 else "waypoints"
    else:
        shape = table.shape  # type: ignore[attr-defined]
        if shape == "raster":
            raise Invalid(lloc, "a raster region takes no lonlat (its file is georeferenced)")
        key = "center" if shape == "disk" else "vertices"
        width = 2
    if getattr(table, key) is not None:
        raise Invalid(lloc, f"give lonlat or {key}, not both")
    if key == "center":
        if not (isinstance(value, list) and len(value) == 2 and not isinstance(value[0], list)):
            raise Invalid(lloc, f"expected one point [lon, lat] (got {_show(value)})")
        return replaced(
            table, center=_metric(frame, _lonlat_rows([value], 2, lloc))[0], lonlat=None
        )
    rows = _lonlat_rows(value, width, lloc)
    if key == "vertices" and len(rows) < 3:
        raise Invalid(lloc, f"needs at least 3 items (got {len(rows)})")
    return replaced(table, **{key: _metric(frame, rows), "lonlat": None})


def export_settings(spec: ScenarioSpec, counts: Sequence[int]) -> dict[str, list[Any]] | None:
    """``[agents.export]`` per agent (file order, then agents added by events in time order:
    ``counts`` gives each group's size in that order); None when no group has the table."""
    groups: list[AgentSpec] = list(spec.agents)
    order = sorted(range(len(spec.events)), key=lambda i: spec.events[i].time)
    groups += [spec.events[i].add for i in order if spec.events[i].add is not None]  # type: ignore[misc]
    if all(g.export is None for g in groups):
        return None
    out: dict[str, list[Any]] = {"altitude": [], "speed": [], "tolerance": [], "finish": []}
    for g, n in zip(groups, counts, strict=True):
        for key in out:
            out[key] += [getattr(g.export, key) if g.export is not None else None] * n
    return out


__all__ = ["EXTRA", "GeoFrame", "export_settings", "frame_of", "need", "resolve_table", "uses_geo"]
