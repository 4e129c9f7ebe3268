"""``dfswarm compare``: every law on the same mission, same vehicles and safety filter; a table
of the same measures for each (:mod:`dfswarm.output.metrics`) and one figure."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..sim.laws import LAWS

if TYPE_CHECKING:
    from ..sim.scenario import Scenario


def compare(
    mission: str | os.PathLike | Scenario,
    laws: Sequence[str] | None = None,
    *,
    out: str | os.PathLike | None = None,
    duration: float | None = None,
    progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``mission`` (a bundled name, a TOML file or a Scenario) once per law and return one
    row of measures per law; with ``out``, write comparison.md/.json/.png there.

    Each law takes its gains from the mission's [controller] table (keys it does not read are
    ignored); the groups' own laws are overridden. ``laws``: default every registered law.
    ``progress(stage)`` is called before each law (``stage`` is its name) and before the files
    are written (``"writing"``); what it returns, if anything, is given the law's steps as
    ``(step, steps)``.
    """
    from ..mission.load import resolve_scenario
    from ..output.comparison import write_comparison
    from ..output.metrics import run_metrics
    from ..sim.laws import make_law
    from ..sim.simulate import simulate

    laws = list(LAWS if laws is None else laws)
    if not laws:
        raise ValueError("laws: name at least one law")
    unknown = [name for name in laws if name not in LAWS]
    if unknown:
        raise ValueError(f"laws: unknown law {unknown[0]!r} (choose from {', '.join(LAWS)})")
    sc = resolve_scenario(mission)
    # the mission law's gains and every other gain the file gave (each law reads its own)
    gains = dict(sc.controller)
    rows, results = [], {}
    for name in laws:
        steps = progress(name) if progress is not None else None
        res = simulate(sc, law=make_law(name, **gains), duration=duration, progress=steps)
        results[name] = res
        rows.append({"law": name, **run_metrics(res)})
    if progress is not None:
        progress("writing")
    if out is not None:  # complete or untouched, like a run directory
        from ..output.io import run_directory

        with run_directory(out, overwrite=True) as stage:
            write_comparison(stage, rows, results, sc.name)
    return rows


def command():
    """The ``dfswarm compare`` click command (built on demand: it uses the CLI's helpers)."""
    import click

    from ..output.io import check_output_dir
    from .common import (
        EXIT_WRITE_FAILED,
        BadInput,
        Progress,
        check_duration,
        handled,
        load,
        one_line,
        refuse_dead_start,
    )

    @click.command(name="compare")
    @click.argument("mission")
    @click.option(
        "--laws",
        default=",".join(LAWS),
        show_default=True,
        help="Comma-separated laws to run.",
    )
    @click.option("--out", required=True, type=click.Path(path_type=Path),
                  help="Output directory (comparison.md, .json, .png).")  # fmt: skip
    @click.option("--duration", type=click.FloatRange(min=0.0), default=None,
                  help="Override the simulated duration [s].")  # fmt: skip
    @click.option("--quiet", "-q", is_flag=True, help="No progress output.")
    @handled
    def compare_cmd(mission: str, laws: str, out: Path, duration: float | None, quiet: bool):
        """Run every law of --laws on MISSION and write a table and a figure to --out."""
        from ..output.comparison import markdown_table

        names = [s.strip() for s in laws.split(",") if s.strip()]
        bad = [s for s in names if s not in LAWS]
        if bad or not names:
            what = f"unknown law {bad[0]!r}" if bad else "name at least one law"
            raise BadInput(f"--laws: {what} (choose from {', '.join(LAWS)})")
        sc = load(mission)  # a bad file is bad input, before anything runs
        if duration is not None:
            check_duration(duration, sc.dt)
        refuse_dead_start(sc)
        check_output_dir(out, overwrite=True)  # an OutputError is bad input (exit 2)

        bars: list[Progress] = []

        def say(stage: str) -> Progress | None:
            for bar in bars:
                bar.close()
            if quiet:
                return None
            if stage == "writing":
                click.echo("writing comparison.md, comparison.json, comparison.png", err=True)
                return None
            k = len(bars) + 1
            click.echo(f"running {stage} ({k}/{len(names)}) ...", err=True)
            bars.append(Progress(f"{stage} ({k}/{len(names)})"))
            return bars[-1]

        try:
            rows = compare(mission, names, out=out, duration=duration, progress=say)
        except OSError as exc:
            click.echo(f"error: cannot write {out}: {one_line(exc)}", err=True)
            raise SystemExit(EXIT_WRITE_FAILED) from None
        finally:
            for bar in bars:
                bar.close()
        click.echo(markdown_table(rows), nl=False)
        click.echo(f"-> {out}/comparison.md, comparison.json, comparison.png")

    return compare_cmd
