"""Map files of a georeferenced mission: GeoTIFF regions and vector ``[[layers]]``.

A GeoTIFF in any CRS is reprojected and resampled onto the mission grid with rasterio; a
vector layer (GeoJSON, GeoPackage, Shapefile: anything GDAL reads, through pyogrio) is read
with shapely and its features become the metric spec tables of today — polygons keep-out
zones (``role = "obstacle"``) or demand regions (``role = "demand"``), points targets
(``role = "targets"``). Every problem is one line naming the file, the feature and what is
wrong, raised before anything is simulated. :func:`resolve` turns a whole georeferenced spec
into the metric spec of today (``lonlat`` keys through :mod:`dfswarm.mission.geo`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from pydantic import BaseModel

from .build_files import MIN_RASTER_LIMIT, RASTER_CELLS_FACTOR
from .geo import GeoFrame, need, replaced, resolve_table
from .spec import (
    EventSpec,
    Invalid,
    LayerSpec,
    Loc,
    ObstacleSpec,
    RegionSpec,
    ScenarioSpec,
    TargetSpec,
    TaskSpec,
)

if TYPE_CHECKING:
    from ..core.grid import Grid

GEOTIFF_SUFFIXES = (".tif", ".tiff")
M = TypeVar("M", bound=BaseModel)


def is_geotiff(name: str | None) -> bool:
    """A region file read as a GeoTIFF in a georeferenced mission (else as a picture)."""
    return name is not None and Path(name).suffix.lower() in GEOTIFF_SUFFIXES


def _one_line(exc: BaseException) -> str:
    cause = exc.__cause__ or exc.__context__
    if "previous exception" in str(exc) and cause is not None:  # rasterio's: GDAL's is better
        exc = cause
    return " ".join((str(exc).strip() or type(exc).__name__).split())


def _file(name: str, base: Path, loc: Loc) -> Path:
    p = Path(name).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise Invalid(loc, f"file not found: {p}")
    return p


# --------------------------------------------------------------------------- GeoTIFF
def raster_values(r: RegionSpec, frame: GeoFrame, grid: Grid, base: Path, loc: Loc) -> np.ndarray:
    """The GeoTIFF of region ``r`` on the mission grid, as an image (row 0 at the top, +y;
    nodata and cells outside the file are 0), times ``scale``."""
    assert r.file is not None
    floc = (*loc, "file")
    dst = geotiff_on_grid(r.file, r.band, r.resampling, frame, grid, base, loc)
    dst = np.where(np.isnan(dst), 0.0, dst)
    if not np.isfinite(dst).all():
        raise Invalid(floc, f"{r.file} holds infinite values on the domain")
    if (dst < 0).any():
        raise Invalid(
            floc, f"{r.file} holds negative values on the domain (min {dst.min():g}): D* is >= 0"
        )
    return dst * (1.0 if r.scale is None else r.scale)


def geotiff_on_grid(
    name: str,
    band: int | None,
    resampling: str | None,
    frame: GeoFrame,
    grid: Grid,
    base: Path,
    loc: Loc,
    key: str = "file",
) -> np.ndarray:
    """A GeoTIFF's band reprojected onto the mission grid with rasterio, as an image (row 0 at
    the top, +y); NaN where it has no data (its nodata, or outside it). Refused in one line at
    ``loc + (key,)``: a missing, foreign, damaged, CRS-less or too large file, one that does
    not overlap the domain, a band it does not have."""
    floc = (*loc, key)
    path = _file(name, base, floc)
    rasterio = need("rasterio", floc)
    from affine import Affine
    from rasterio.crs import CRS
    from rasterio.enums import Resampling
    from rasterio.warp import reproject, transform_bounds

    (x0, x1), (y0, y1) = grid.bounds
    limit = max(MIN_RASTER_LIMIT, RASTER_CELLS_FACTOR * grid.size)
    dst = np.full((grid.ny, grid.nx), np.nan)
    try:
        with warnings.catch_warnings(), rasterio.Env(CPL_LOG="/dev/null"):
            warnings.simplefilter("ignore")  # e.g. NotGeoreferencedWarning: checked just below
            with rasterio.open(path) as src:
                if src.crs is None:
                    raise Invalid(floc, f"{name} states no CRS: not a GeoTIFF that can be placed")
                band = band or 1
                if band > src.count:
                    raise Invalid((*loc, "band"), f"{name} has {src.count} band(s) (got {band})")
                if src.width * src.height > limit:
                    raise Invalid(
                        floc,
                        f"{name} is too large: {src.width} x {src.height} pixels (at most "
                        f"{limit:,} for this {grid.nx} x {grid.ny} grid)",
                    )
                dst_crs = CRS.from_wkt(frame.crs.to_wkt())
                left, bottom, right, top = transform_bounds(src.crs, dst_crs, *src.bounds)
                if not (left < x1 and right > x0 and bottom < y1 and top > y0):
                    raise Invalid(
                        floc,
                        f"{name} does not overlap the domain: it covers x {left:.6g} to "
                        f"{right:.6g}, y {bottom:.6g} to {top:.6g} in the mission's CRS "
                        f"({src.crs.to_string() or 'its CRS'} transformed)",
                    )
                values = src.read(band)  # the whole band first: a damaged file fails here
                reproject(
                    source=values,
                    destination=dst,
                    src_transform=src.transform,
                    src_crs=src.crs,
                    src_nodata=src.nodata,
                    dst_transform=Affine(grid.dx, 0.0, x0, 0.0, -grid.dy, y1),
                    dst_crs=dst_crs,
                    dst_nodata=np.nan,
                    resampling=Resampling[resampling or "bilinear"],
                )
    except Invalid:
        raise
    except Exception as exc:  # rasterio's and GDAL's errors: a truncated or foreign file
        raise Invalid(floc, f"cannot read GeoTIFF {name}: {_one_line(exc)}") from None
    return dst


# --------------------------------------------------------------------------- vector layers
_KEYS = {"obstacle": (), "demand": ("level", "task"), "targets": ("footprint", "task")}
_TYPES = {"obstacle": "Polygon", "demand": "Polygon", "targets": "Point"}


def layer_tables(
    layer: LayerSpec,
    frame: GeoFrame,
    grid: Grid,
    base: Path,
    loc: Loc,
    footprints: Collection[str] = (),
) -> list[Any]:
    """The spec tables (obstacles, regions or targets, in metres) of one ``[[layers]]``."""
    for key in ("level", "footprint", "task"):
        if getattr(layer, key) is not None and key not in _KEYS[layer.role]:
            raise Invalid((*loc, key), f"not a key for role = {layer.role!r}")
    if layer.role == "targets":
        if layer.footprint is None:
            raise Invalid((*loc, "footprint"), "missing required key (for role = 'targets')")
        if footprints and layer.footprint not in footprints:
            known = ", ".join(sorted(footprints))
            raise Invalid(
                (*loc, "footprint"), f"unknown footprint {layer.footprint!r} (known: {known})"
            )
    floc = (*loc, "file")
    path = _file(layer.file, base, floc)
    need("pyproj", floc)
    need("shapely", floc)
    pyogrio = need("pyogrio", floc)
    import shapely
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    name = layer.file
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pyogrio warns of odd files: reported as errors
            meta, fids, wkb, values = pyogrio.raw.read(
                path, layer=layer.layer, where=layer.where, return_fids=True
            )
    except Exception as exc:  # not a vector file, a bad `where`, an unknown layer
        raise Invalid(floc, f"cannot read {name}: {_one_line(exc)}") from None
    if len(wkb) == 0:
        which = f" where {layer.where}" if layer.where else ""
        raise Invalid(floc, f"{name}: the layer has no features{which}")
    props = {str(k): v for k, v in zip(meta["fields"], values, strict=True)}
    label = _labels(fids, props)
    geoms = []
    for i, g in enumerate(wkb):
        geom = shapely.from_wkb(g) if g is not None else None
        if geom is None or geom.is_empty:
            raise Invalid(floc, f"{name}: {label(i)}: has no geometry")
        if not geom.is_valid:
            raise Invalid(
                floc, f"{name}: {label(i)}: invalid geometry ({shapely.is_valid_reason(geom)})"
            )
        want = _TYPES[layer.role]
        if geom.geom_type not in (want, f"Multi{want}"):
            raise Invalid(
                floc,
                f"{name}: {label(i)}: is a {geom.geom_type}, and role = {layer.role!r} takes "
                f"{want.lower()}s",
            )
        geoms.append(geom)
    stated = layer.crs or meta.get("crs")
    if stated is None:
        _no_crs(geoms, grid, name, label, loc)
        src = frame.crs
    else:
        try:
            src = CRS.from_user_input(stated)
        except CRSError:
            raise Invalid((*loc, "crs") if layer.crs else floc, f"unknown CRS {stated!r}") from None
    to_metric = Transformer.from_crs(src, frame.crs, always_xy=True)

    def move(xy: np.ndarray) -> np.ndarray:
        x, y = to_metric.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    (x0, x1), (y0, y1) = grid.bounds
    domain = shapely.box(x0, y0, x1, y1)
    out: list[Any] = []
    for i, geom in enumerate(geoms):
        g = shapely.transform(geom, move)
        if not np.isfinite(shapely.get_coordinates(g)).all():
            raise Invalid(floc, f"{name}: {label(i)}: cannot be transformed into the mission's CRS")
        inside = domain.covers(g) if layer.role == "targets" else domain.intersects(g)
        if not inside:
            b = ", ".join(f"{v:.6g}" for v in g.bounds)
            raise Invalid(
                floc,
                f"{name}: {label(i)}: lies outside the domain (its bounds in the mission's CRS: "
                f"{b}; is the layer's CRS {src.to_string()} right?)",
            )
        out += _tables(layer, g, props, i, name, label, loc)
    return out


def _labels(fids: Sequence[Any], props: dict[str, Any]) -> Any:
    """A feature's name in messages: its number in the file, and its id or name if it has one."""
    key = next((k for k in ("name", "id", "NAME", "ID") if k in props), None)

    def label(i: int) -> str:
        text = f"feature {int(fids[i])}"
        if key is not None and props[key][i] is not None:
            text += f" ({key} {props[key][i]!r})"
        return text

    return label


def _no_crs(geoms: Sequence[Any], grid: Grid, name: str, label: Any, loc: Loc) -> None:
    """A file that states no CRS is read in the mission's; degrees there are a mistake."""
    import shapely

    (x0, x1), (y0, y1) = grid.bounds
    xy = shapely.get_coordinates(list(geoms))
    looks_degrees = (np.abs(xy[:, 0]) <= 180).all() and (np.abs(xy[:, 1]) <= 90).all()
    inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
    if looks_degrees and not inside.any():
        raise Invalid(
            (*loc, "file"),
            f"{name} states no CRS and its coordinates look like degrees while the domain is in "
            'metres: give crs = "EPSG:4326" (or the file\'s CRS) in this [[layers]] table',
        )


def _tables(
    layer: LayerSpec, g: Any, props: dict[str, Any], i: int, name: str, label: Any, loc: Loc
) -> list[Any]:
    """One feature (already in metres) as spec tables."""
    import shapely

    parts = list(getattr(g, "geoms", [g]))
    if layer.role == "targets":
        pts = [[float(p.x), float(p.y)] for p in parts]
        return [TargetSpec.model_validate({"footprint": layer.footprint, "positions": pts})]
    level = _level(layer, props, i, name, label, loc) if layer.role == "demand" else None
    out: list[Any] = []
    for poly in parts:
        if len(poly.interiors):
            raise Invalid(
                (*loc, "file"),
                f"{name}: {label(i)}: a polygon with holes is not supported (split it in pieces)",
            )
        ring = shapely.get_coordinates(poly.exterior)[:-1]
        vertices = [[float(x), float(y)] for x, y in ring]
        if layer.role == "obstacle":
            out.append(ObstacleSpec.model_validate({"shape": "polygon", "vertices": vertices}))
        else:
            table = {"shape": "polygon", "vertices": vertices, "level": level}
            out.append(RegionSpec.model_validate(table))
    return out


def _level(
    layer: LayerSpec, props: dict[str, Any], i: int, name: str, label: Any, loc: Loc
) -> float:
    """A demand feature's level: the ``level`` number, or its value of the property named."""
    if layer.level is None or isinstance(layer.level, float | int):
        return 1.0 if layer.level is None else float(layer.level)
    key = layer.level
    if key not in props:
        have = ", ".join(props) or "none"
        raise Invalid((*loc, "level"), f"{name} has no property {key!r} (properties: {have})")
    v = props[key][i]
    if v is None or (isinstance(v, float) and math.isnan(v)):
        raise Invalid((*loc, "file"), f"{name}: {label(i)}: property {key!r} is missing")
    try:
        level = float(v)
    except (TypeError, ValueError):
        raise Invalid(
            (*loc, "file"), f"{name}: {label(i)}: property {key!r} is not a number (got {v!r})"
        ) from None
    if not (math.isfinite(level) and level >= 0):
        raise Invalid(
            (*loc, "file"),
            f"{name}: {label(i)}: property {key!r} must be a finite number >= 0 (got {level:g})",
        )
    return level


# --------------------------------------------------------------------------- the whole spec
def resolve(spec: ScenarioSpec, frame: GeoFrame, grid: Grid, base: Path) -> ScenarioSpec:
    """``spec`` in the mission's metres: every ``lonlat`` transformed, every layer's features
    added as obstacles, regions and targets (GeoTIFF regions are read by the builder)."""

    def each(tables: Sequence[M], loc: Loc) -> list[M]:
        return [resolve_table(frame, t, (*loc, i)) for i, t in enumerate(tables)]

    agents = each(spec.agents, ("agents",))
    events: list[EventSpec] = []
    for i, e in enumerate(spec.events):
        add = None if e.add is None else resolve_table(frame, e.add, ("events", i, "add"))
        events.append(replaced(e, add=add) if add is not e.add else e)
    changes: dict[str, Any] = {"agents": agents, "events": events}
    obstacles: list[ObstacleSpec] = each(spec.obstacles, ("obstacles",))
    targets = None if spec.targets is None else each(spec.targets, ("targets",))
    regions = None if spec.regions is None else each(spec.regions, ("regions",))
    tasks = None
    if spec.tasks is not None:
        tasks = [
            replaced(
                t,
                targets=each(t.targets, ("tasks", k, "targets")),
                regions=each(t.regions, ("tasks", k, "regions")),
            )
            for k, t in enumerate(spec.tasks)
        ]
    for i, layer in enumerate(spec.layers):
        loc: Loc = ("layers", i)
        found: list[Any] = layer_tables(layer, frame, grid, base, loc, spec.footprints.keys())
        if layer.role == "obstacle":
            obstacles += found
            continue
        if tasks is None:
            if layer.task is not None:
                raise Invalid((*loc, "task"), "only for a file with [[tasks]]")
            if layer.role == "demand":
                regions = [*(regions or []), *found]
            else:
                targets = [*(targets or []), *found]
            continue
        k = _task_index(tasks, layer.task, loc)
        key = "regions" if layer.role == "demand" else "targets"
        tasks[k] = replaced(tasks[k], **{key: [*getattr(tasks[k], key), *found]})
    changes.update(obstacles=obstacles, targets=targets, regions=regions, tasks=tasks)
    out = spec.model_copy(update=changes)  # the given keys stay as the file set them
    return out


def _task_index(tasks: Sequence[TaskSpec], name: str | None, loc: Loc) -> int:
    names = [t.name for t in tasks]
    if name is None:
        if len(tasks) == 1:
            return 0
        raise Invalid(
            (*loc, "task"), f"missing required key (the file has tasks {', '.join(names)})"
        )
    if name not in names:
        raise Invalid((*loc, "task"), f"unknown task {name!r} (known: {', '.join(names)})")
    return names.index(name)
