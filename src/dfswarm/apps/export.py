"""``dfswarm export RUNDIR --to FORMATS``: a finished run in the formats vehicles and GIS tools
read (GeoJSON, GeoTIFF, QGroundControl plans, MAVLink WPL, a ROS 2 bag); see
:mod:`dfswarm.output.export`."""

from __future__ import annotations

from pathlib import Path

import click

from .common import BadInput, handled, out_path


def command() -> click.Command:
    @click.command(name="export")
    @click.argument("run_dir", type=click.Path(path_type=Path))
    @click.option(
        "--to",
        "to",
        required=True,
        help="Formats, comma-separated: geojson, geotiff, qgc, wpl, ros2bag, or all.",
    )
    @click.option(
        "--out",
        "out",
        callback=out_path,
        default=None,
        help="Export directory (default: RUN_DIR/export).",
    )
    @click.option("--overwrite", is_flag=True, help="Replace an earlier export (once done).")
    @handled
    def export(run_dir: Path, to: str, out: Path | None, overwrite: bool) -> None:
        """Export the finished run in RUN_DIR (its trajectory.nc) for vehicles and GIS tools."""
        from ..mission.load import load_scenario
        from ..output.export import ExportError, export_run, parse_formats

        try:
            formats = parse_formats(to)
            target, manifest = export_run(
                run_dir, formats, out, overwrite=overwrite, load_scenario=load_scenario
            )
        except ExportError as exc:
            raise BadInput(exc) from None
        files = sum(len(v["files"]) for v in manifest["formats"].values())
        took = sum(v["wall_time_s"] for v in manifest["formats"].values())
        click.echo(f"{', '.join(formats)}: {files} files in {took:.2f} s -> {target}")

    return export
