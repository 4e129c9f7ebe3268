"""A group's altitudes and vertical limits, built from a validated spec: ``[[agents]]
altitudes`` and the ``min_altitude``, ``max_altitude``, ``max_climb_rate`` keys of
``[agents.vehicle]`` (any model), checked against each other and against the group's DFs;
and the ground they fly over (``[domain] terrain``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.altitude import AltitudeFootprint
from ..core.footprints import Footprint
from ..core.limits import LENGTH
from ..sim.altitude import ALTITUDE_KEYS, ALTITUDE_PARAMS, AltitudeLimits
from ..sim.terrain import Terrain
from .plugins import validate_params
from .spec import AgentSpec, Invalid, Loc, _show


class AerialInputs:
    """Mixed into :class:`dfswarm.mission.build.Builder`."""

    def _altitudes(
        self, g: AgentSpec, n: int, taskmap: Mapping[str, Footprint], loc: Loc
    ) -> tuple[np.ndarray | None, AltitudeLimits | None]:
        """(initial altitudes, vertical limits) of a group, or (None, None) for a planar one."""
        table = {} if g.vehicle is None else g.vehicle.params()
        given = {k: v for k, v in table.items() if k in ALTITUDE_KEYS}
        vloc = (*loc, "vehicle")
        aerial_fp = next((k for k, fp in taskmap.items() if isinstance(fp, AltitudeFootprint)),
                         None)  # fmt: skip
        if g.altitudes is None:
            if given:
                raise Invalid((*vloc, next(iter(given))), "the group gives no altitudes")
            if aerial_fp is not None:
                raise Invalid((*loc, "altitudes"), "missing required key (the group's DF for "
                              f"task {aerial_fp!r} depends on altitude)")  # fmt: skip
            if g.altitude_gain is not None:
                raise Invalid((*loc, "altitude_gain"), "the group gives no altitudes")
            return None, None
        z = self._altitude_values(g.altitudes, n, (*loc, "altitudes"))
        values = validate_params(ALTITUDE_PARAMS, given, vloc, "the vertical limits")
        try:
            lim = AltitudeLimits(**values)
        except ValueError as exc:
            raise Invalid(vloc, str(exc)) from None
        if aerial_fp is not None and lim.min_altitude <= 0:
            raise Invalid((*vloc, "min_altitude"), "must be > 0: the group's DF for task "
                          f"{aerial_fp!r} depends on altitude (missing or 0)")  # fmt: skip
        for task, fp in taskmap.items():  # the DF stays within its own bounds at every altitude
            if not isinstance(fp, AltitudeFootprint):
                continue
            for key, zz in (("min_altitude", lim.min_altitude), ("max_altitude", lim.max_altitude)):
                zv = float(zz if zz is not None else z.max())
                try:
                    fp.at(zv)
                except ValueError as exc:
                    where = (*vloc, key) if key in given else (*loc, "altitudes")
                    raise Invalid(
                        where, f"the DF for task {task!r} at altitude {zv:g}: {exc}"
                    ) from None
        for i, zi in enumerate(z):
            why = lim.check(float(zi))
            if why is not None:
                where = (*loc, "altitudes", i) if isinstance(g.altitudes, list) else \
                    (*loc, "altitudes")  # fmt: skip
                raise Invalid(where, why)
        return z, lim

    @staticmethod
    def _altitude_values(value: Any, n: int, loc: Loc) -> np.ndarray:
        values = value if isinstance(value, list) else [value]
        for i, v in enumerate(values):
            where = (*loc, i) if isinstance(value, list) else loc
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise Invalid(where, f"expected a number (got {_show(v)})")
            if not (math.isfinite(v) and 0 < v <= LENGTH.le):
                raise Invalid(where, f"must be > 0 and at most {LENGTH.le:g} (got {_show(v)})")
        if isinstance(value, list) and len(values) != n:
            raise Invalid(
                loc, f"expected one number or {n} (one per agent) (got {len(values)} numbers)"
            )
        return np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()


class TerrainInput:
    """``[domain] terrain``, mixed into :class:`dfswarm.mission.build.Builder` (needs
    ``spec``, ``grid``, ``geo``, ``base`` and the file checks of ``FileInputs``)."""

    spec: Any
    grid: Any
    geo: Any
    base: Any

    def _terrain(self, aerial: bool) -> Terrain | None:
        """The ground under the mission (None without ``terrain``): a .npy with one elevation
        per grid cell (row 0 at the top), or a GeoTIFF reprojected onto the grid."""
        name = self.spec.domain.terrain
        if name is None:
            return None
        loc: Loc = ("domain", "terrain")
        if not aerial:
            raise Invalid(loc, "only a mission whose agents have altitudes flies over terrain "
                          "(give [[agents]] altitudes)")  # fmt: skip
        from .geo_files import geotiff_on_grid, is_geotiff

        g = self.grid
        if is_geotiff(name):
            if self.geo is None:
                why = "a GeoTIFF terrain needs a mission on a map ([domain] crs or origin)"
                raise Invalid(loc, f"{why}; else give a .npy with one elevation per grid cell")
            img = geotiff_on_grid(name, None, "bilinear", self.geo, g, self.base, ("domain",),
                                  key="terrain")  # fmt: skip
            p = Path(name).expanduser()
            name = str(p if p.is_absolute() else Path(self.base) / p)
            if np.isnan(img).any():
                gaps = int(np.isnan(img).sum())
                raise Invalid(loc, f"{name} has no elevation for {gaps} of the grid's "
                              f"{g.size} cells (nodata, or outside the file)")  # fmt: skip
        elif Path(name).suffix.lower() == ".npy":
            path = self._path(name, loc)  # type: ignore[attr-defined]
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise Invalid(loc, f"cannot read {path}: {exc}") from None
            if arr.dtype.kind not in "biuf":
                raise Invalid(loc, f"{path} must hold real numbers (its dtype is {arr.dtype})")
            if arr.shape != (g.ny, g.nx):
                got = " x ".join(map(str, arr.shape)) or "a scalar"
                raise Invalid(loc, f"{path} is {got}; the grid needs {g.ny} x {g.nx} (rows x "
                              "columns: one elevation per cell, row 0 at the top)")  # fmt: skip
            img = np.asarray(arr, dtype=float)
            if not np.isfinite(img).all():
                raise Invalid(loc, f"{path} holds values that are not finite")
            name = str(path)
        else:
            raise Invalid(loc, f"must be a .npy (one elevation per grid cell) or a GeoTIFF "
                          f"(.tif, on a map) (got {name!r})")  # fmt: skip
        if (np.abs(img) > LENGTH.le).any():
            raise Invalid(loc, f"elevations must lie within ±{LENGTH.le:g} ({LENGTH.why})")
        return Terrain.from_image(g, img, name)
