"""Results out, in the formats vehicles and GIS tools read: each module writes one format from a
finished run directory (:func:`dfswarm.output.export.run.read_run`).

=========  ==========================================================  ======================
format     files                                                       written with
=========  ==========================================================  ======================
geojson    ``tracks.geojson`` (tracks, targets, zones; WGS 84)          shapely + json
geotiff    ``coverage.tif``, ``desired.tif``, ``error.tif``             rasterio
qgc        ``plans/agent_N.plan`` (QGroundControl plans)                json
wpl        ``wpl/agent_N.tolXm.waypoints`` (``QGC WPL 110``)            pymavlink
ros2bag    ``bag/`` (rosbag2, MCAP storage)                             rosbags
=========  ==========================================================  ======================

An export directory is written like a run directory (:func:`dfswarm.output.io.run_directory`):
complete, with its manifest ``export.json``, or untouched.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..rundir import EXPORT_MANIFEST, run_directory
from .run import ExportError, RunData, need, read_run

FORMATS = ("geojson", "geotiff", "qgc", "wpl", "ros2bag")
NEEDS_CRS = ("geojson", "qgc", "wpl")  # longitude and latitude: a run on a map
PACKAGES = {
    "geojson": ("pyproj", "shapely"),
    "geotiff": ("rasterio",),
    "qgc": ("pyproj", "shapely"),
    "wpl": ("pyproj", "shapely", "pymavlink"),
    "ros2bag": ("rosbags",),
}
EXPORT_DIR = "export"


def parse_formats(text: str) -> list[str]:
    """``"qgc,ros2bag"`` or ``"all"`` → the formats, in the table's order."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ExportError("no export format given (formats: " + ", ".join(FORMATS) + ", all)")
    if "all" in names:
        return list(FORMATS)
    unknown = [n for n in names if n not in FORMATS]
    if unknown:
        raise ExportError(
            f"unknown export format {unknown[0]!r} (formats: {', '.join(FORMATS)}, all)"
        )
    return [f for f in FORMATS if f in names]


def check_formats(formats: Sequence[str], georeferenced: bool, where: str) -> None:
    """Refuse, before any work, formats that this run cannot give or this install cannot write."""
    if not georeferenced:
        for f in formats:
            if f in NEEDS_CRS:
                raise ExportError(
                    f"{where}: the {f} export needs a mission on a map, and this one has no CRS "
                    '(give [domain] crs = "EPSG:..." or origin = [lat, lon])'
                )
    for f in formats:
        for module in PACKAGES[f]:
            need(module, f"the {f} export")


def write_exports(
    run: RunData,
    formats: Sequence[str],
    directory: Path,
    scenario: Any = None,
    run_path: Path | None = None,
) -> dict[str, Any]:
    """Write ``formats`` of ``run`` into the existing, empty ``directory``; returns the
    manifest (also written there as export.json). ``scenario``, the run's own, lets the bag
    carry the fields over time (:func:`dfswarm.output.export.ros2bag.field_frames`);
    ``run_path``, where the run will be once it is in place (a run exported while it is
    still being staged), is what the manifest names instead of ``run.path``."""
    from . import geojson, geotiff, qgc, ros2bag, wpl

    writers = {
        "geojson": lambda: geojson.write(run, directory),
        "geotiff": lambda: geotiff.write(run, directory),
        "qgc": lambda: qgc.write(run, directory / "plans"),
        "wpl": lambda: wpl.write(run, directory / "wpl"),
        "ros2bag": lambda: ros2bag.write(run, directory, scenario),
    }
    manifest: dict[str, Any] = {
        "run": str(run_path if run_path is not None else run.path),
        "scenario": run.name,
        "frame": (run.geo or {}).get("frame"),
        "formats": {},
    }
    for f in formats:
        t0 = time.perf_counter()
        files = writers[f]()
        manifest["formats"][f] = {"files": files, "wall_time_s": time.perf_counter() - t0}
    text = json.dumps(manifest, indent=2, allow_nan=False) + "\n"
    (directory / EXPORT_MANIFEST).write_text(text, encoding="utf-8")
    return manifest


def export_run(
    run_dir: str | Path,
    formats: Sequence[str],
    out: str | Path | None = None,
    overwrite: bool = False,
    scenario: Any = None,
    load_scenario: Callable[[str], Any] | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Export the finished run in ``run_dir`` to ``out`` (default ``run_dir/export``): the
    directory is complete or untouched. Returns it and its manifest. ``scenario`` (the run's),
    or ``load_scenario`` to read it again from the file the run names, gives the bag the
    fields over time."""
    run = read_run(run_dir)
    check_formats(formats, run.crs_wkt is not None, str(run_dir))
    if scenario is None and load_scenario is not None and "ros2bag" in formats and run.source:
        try:  # the mission file again, for the bag's fields over time (checked against the run)
            scenario = load_scenario(run.source)
        except Exception:  # moved, changed, or not loadable here: the final fields only
            scenario = None
    target = Path(out) if out is not None else Path(run_dir) / EXPORT_DIR
    with run_directory(target, overwrite=overwrite) as stage:
        manifest = write_exports(run, formats, stage, scenario)
    return target, manifest


__all__ = [
    "FORMATS",
    "ExportError",
    "check_formats",
    "export_run",
    "parse_formats",
    "read_run",
    "write_exports",
]
