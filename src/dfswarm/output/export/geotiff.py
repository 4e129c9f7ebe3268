"""The final fields as GeoTIFFs (rasterio): ``coverage.tif`` (D, the swarm's DFs summed),
``desired.tif`` (D*) and ``error.tif`` (E = D* − D), one float64 band per task, in the
mission's CRS with the grid's affine transform, so that QGIS or GDAL open them in place."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .run import RunData, need

FIELDS = {
    "coverage": "current task DF D = D* - E at the final time (Eq. 4)",
    "desired": "desired task DF D* at the final time (Eq. 5, 17)",
    "error": "task error function E = D* - D at the final time (Eq. 6)",
}


def field_values(run: RunData, name: str) -> np.ndarray:
    """(K, nx, ny): the run's final field ``name``."""
    if name == "desired":
        return run.desired
    if name == "error":
        return run.error
    return run.desired - run.error


def raster_rows(values: np.ndarray) -> np.ndarray:
    """A field laid out [ix, iy] (y up) as raster rows (row 0 at the top, +y)."""
    return np.ascontiguousarray(values.T[::-1, :])


def write(run: RunData, directory: Path) -> list[dict[str, Any]]:
    """Write the three GeoTIFFs into ``directory``; returns what each file is."""
    rasterio = need("rasterio", "the GeoTIFF export")
    from affine import Affine
    from rasterio.crs import CRS

    (x0, _), (_, y1) = run.bounds
    transform = Affine(run.dx, 0.0, x0, 0.0, -run.dy, y1)
    crs = CRS.from_wkt(run.crs_wkt) if run.crs_wkt is not None else None
    written = []
    for name, what in FIELDS.items():
        values = field_values(run, name)
        k, nx, ny = values.shape
        path = directory / f"{name}.tif"
        profile = {
            "driver": "GTiff",
            "width": nx,
            "height": ny,
            "count": k,
            "dtype": "float64",
            "crs": crs,
            "transform": transform,
            "compress": "deflate",
        }
        with rasterio.open(path, "w", **profile) as dst:
            for band in range(k):
                dst.write(raster_rows(values[band]), band + 1)
                dst.set_band_description(band + 1, run.task_names[band])
            dst.update_tags(
                field=name,
                long_name=what,
                time_s=f"{run.time[-1]!r}",
                scenario=run.name,
                frame=(run.geo or {}).get("frame") or "the mission's own frame (no CRS)",
            )
        written.append(
            {
                "file": path.name,
                "what": what,
                "bands": run.task_names,
                "crs": (run.geo or {}).get("crs") or (run.geo or {}).get("frame"),
            }
        )
    return written
