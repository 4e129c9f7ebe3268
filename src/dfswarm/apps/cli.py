"""The ``dfswarm`` command: parse arguments, call the public API, report in one line.

Exit status: 0 ok; 2 bad input (a scenario that does not load, an output path that cannot be
used, a run that would not fit in memory), one line on stderr ``error: <message>``, nothing
written; 3 a run that went wrong (a non-finite cost, command or position), nothing kept;
1 an output that could not be written (a full disk); 130 interrupted (Ctrl-C). A run
directory is complete or untouched (see :func:`dfswarm.output.io.run_directory`).
"""

from __future__ import annotations

import functools
import signal
import sys


def _interrupted_while_starting(signum, frame):  # Ctrl-C during the imports: no traceback
    sys.stderr.write("interrupted\n")
    raise SystemExit(130)


try:  # restored at the end of this module
    _SIGINT = signal.signal(signal.SIGINT, _interrupted_while_starting)
except ValueError:  # imported outside the main thread
    _SIGINT = None

from pathlib import Path  # noqa: E402

import click  # noqa: E402

from ..sim.laws import LAWS  # noqa: E402
from .common import (  # noqa: E402
    BadInput,
    Progress,
    RunFailed,
    check_duration,
    handled,
    interrupt_in_callback,
    interruptible,
    kernels_compiled,
    load,
    one_line,
    out_path,
    phase,
    printable,
    refuse_dead_start,
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dfswarm", prog_name="dfswarm")
def main() -> None:
    """Cooperative control of swarms with descriptor functions."""
    sys.unraisablehook = interrupt_in_callback
    _plugins()


def _registered_law(value: str | None) -> str | None:
    """``--law``: a registered law (the registry is read now, after the plug-ins loaded)."""
    if value is not None and value not in LAWS:
        raise click.BadParameter(f"{value!r} is not a registered law ({LAWS.choices()})")
    return value


def _plugins() -> None:
    """Installed plug-ins (entry points ``dfswarm.plugins``) before any option is read, so
    that ``--law`` knows their laws; a plug-in that fails to load is bad input (exit 2)."""
    from ..core.registry import load_entry_points

    try:
        load_entry_points()
    except ValueError as exc:
        click.echo(f"error: {exc}", err=True)
        raise SystemExit(2) from None


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    required=True,
    callback=out_path,
    help="Output directory (summary.json, trajectory.nc, figure.png).",
)
@click.option(
    "--law",
    default=None,
    callback=lambda ctx, param, value: _registered_law(value),
    help=f"Override every group's control law (keeping its gains): {', '.join(LAWS)} or a "
    "law an installed plug-in registers.",
)
@click.option(
    "--duration",
    type=click.FloatRange(min=0.0),
    default=None,
    help="Override the simulated duration [s].",
)
@click.option(
    "--backend",
    type=click.Choice(["fast", "reference"]),
    default="fast",
    show_default=True,
    help="Numerical backend.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.option("--no-figure", is_flag=True, help="Do not draw figure.png.")
@click.option("--overwrite", is_flag=True, help="Replace the run already in --out (once done).")
@click.option("--force", is_flag=True, help="Run even past the machine's available memory.")
@click.option(
    "--animate",
    type=click.Choice(["gif", "mp4"]),
    default=None,
    help="Also write animation.gif (or .mp4, needs ffmpeg) of the run.",
)
@click.option(
    "--export",
    "export",
    default=None,
    help="Also export into OUT/export: geojson, geotiff, qgc, wpl, ros2bag or all.",
)
@handled
def run(
    scenario: str,
    out: Path,
    law: str | None,
    duration: float | None,
    backend: str,
    quiet: bool,
    no_figure: bool,
    overwrite: bool,
    force: bool,
    animate: str | None,
    export: str | None,
) -> None:
    """Simulate SCENARIO (a bundled name or a TOML file) and save the result in --out."""
    from ..output.budget import check_budget
    from ..output.io import check_output_dir, run_directory, write_result_files
    from ..sim.simulate import simulate
    from ..sim.simulator import SimulationError

    with phase(f"loading {printable(scenario)}", enabled=not quiet):  # a huge file takes a while
        sc = load(scenario)
    name = printable(sc.name)
    formats = _export_formats(export, sc, scenario)
    if duration is not None:
        check_duration(duration, sc.dt)
    check_output_dir(out, overwrite)
    if animate == "mp4":
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            raise BadInput("--animate mp4 needs the ffmpeg program on the PATH (or --animate gif)")
    try:
        note = check_budget(sc, duration=duration, force=force)
    except ValueError as exc:
        raise BadInput(exc) from None
    talk = not quiet
    if talk and note:
        click.echo(printable(note), err=True)
    compiling = backend == "fast" and not kernels_compiled()
    if talk and compiling:
        click.echo("compiling the numerical kernels (first run only, cached afterwards)", err=True)
    with phase(f"{name}: preparing the run", enabled=talk and not compiling):
        # the fields at t = 0: a cost that cannot guide anyone is refused before the run
        sim = refuse_dead_start(sc, law=law, backend=backend, duration=duration)
    with run_directory(out, overwrite=overwrite) as stage:
        with Progress(name, enabled=talk) as progress:
            try:
                result = simulate(sc, simulator=sim, progress=interruptible(progress))
            except SimulationError as exc:
                raise RunFailed(exc) from None
        files = "summary.json, trajectory.nc" + ("" if no_figure else ", figure.png")
        with phase(f"writing {files}", enabled=talk):
            write_result_files(result, stage, figure=not no_figure)
        if animate:
            from ..output.animate import animate as _animate

            frames = Progress(f"encoding animation.{animate}", unit="frame", enabled=talk)
            with frames:
                _animate(result, stage / f"animation.{animate}", progress=frames)
        if formats:
            from ..output.export import read_run, write_exports

            with phase("exporting " + ", ".join(formats), enabled=talk):
                (stage / "export").mkdir()
                write_exports(read_run(stage), formats, stage / "export", sc, Path(out))
    click.echo(
        f"{name}: final cost {result.cost[-1]:.6g} (initial {result.cost[0]:.6g}), "
        f"{result.steps} steps{' (stopped early)' if result.stopped_early else ''}, "
        f"{result.wall_time_s:.2f} s -> {printable(str(out))}"
    )


def _export_formats(text: str | None, sc, scenario: str) -> list[str]:
    """``--export``: the formats, refused before the run if this mission cannot give them."""
    if text is None:
        return []
    from ..output.export import ExportError, check_formats, parse_formats

    try:
        formats = parse_formats(text)
        check_formats(formats, bool(sc.geo and sc.geo.get("crs_wkt")), scenario)
    except ExportError as exc:
        raise BadInput(f"--export: {exc}") from None
    return formats


@main.command()
@click.argument("scenario")
@handled
def validate(scenario: str) -> None:
    """Check SCENARIO (a bundled name or a TOML file) without running it."""
    sc = load(scenario)
    nx, ny = sc.grid.shape
    n, m = sc.n_agents, len(sc.tasks)
    counts = f"{n} agent{'s' * (n != 1)}, {m} task{'s' * (m != 1)}"
    click.echo(f"{scenario}: ok ({counts}, grid {nx} x {ny})")


@main.command(name="list")
@handled
def list_() -> None:
    """List the bundled scenarios with their one-line description."""
    from ..mission.load import bundled_description, bundled_scenarios

    names = list(bundled_scenarios())
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            first = bundled_description(name)
        except (ValueError, OSError) as exc:
            first = f"(invalid: {one_line(exc)})"
        click.echo(f"{name:<{width}}  {first}".rstrip())


@main.command()
@click.argument("names", nargs=-1)
@click.option(
    "--out",
    "out",
    required=True,
    callback=out_path,
    help="Output directory (one folder per figure + REPRODUCTION.md).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@click.option("--overwrite", is_flag=True, help="Replace the reproduction already in --out.")
@handled
def reproduce(names: tuple[str, ...], out: Path, quiet: bool, overwrite: bool) -> None:
    """Re-run the paper's figures (NAMES, or all of them) and write REPRODUCTION.md."""
    from ..output.io import run_directory
    from ..paper.reproduce import reproduce as _reproduce

    if not quiet and not kernels_compiled():
        click.echo("compiling the numerical kernels (first run only, cached afterwards)", err=True)
    bars: list[Progress] = []

    def bar(label: str) -> Progress:
        for b in bars:
            b.close()
        bars.append(Progress(label))
        return bars[-1]

    with run_directory(out, overwrite=overwrite) as stage:
        try:  # no names, or "all": every figure (reproduce.figure_names decides)
            report = _reproduce(list(names) or None, stage, quiet=quiet, progress=bar)
        except (ValueError, LookupError) as exc:  # an unknown name, a scenario that fails
            raise BadInput(exc) from None
        finally:
            for b in bars:
                b.close()
    click.echo(f"reproduction report: {out / Path(report).name}")


@main.command()
@click.option("--json", "json_out", is_flag=True, help="Print the results as JSON.")
@click.option(
    "--plot",
    callback=out_path,
    default=None,
    help="Write a scaling plot to this file (PNG).",
)
@click.option("--quick", is_flag=True, help="A reduced set of cases.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Cores for the all-cores column (default: every core).")  # fmt: skip
@handled
def bench(json_out: bool, plot: Path | None, quick: bool, threads: int | None) -> None:
    """Time dfswarm's control step against a dense NumPy step (every agent over every cell)."""
    from ..output.io import check_output_file
    from .bench import main as _bench

    if plot is not None:
        check_output_file(plot)  # before the bench, not after it

    extra = {} if threads is None else {"threads": threads}
    _bench(json_out=json_out, plot=plot, quick=quick, **extra)


@main.command()
@click.argument("name")
@click.option(
    "--out",
    "out",
    callback=out_path,
    default=None,
    help="Write NAME.toml and the data files it names into this directory (made if needed).",
)
@click.option("--overwrite", is_flag=True, help="Replace files already in --out.")
@handled
def show(name: str, out: Path | None, overwrite: bool) -> None:
    """Print the bundled scenario NAME's TOML (a file to start from: dfswarm show example), or
    with --out write it and every data file it reads (rasters, σ images) into a directory."""
    import tomllib

    from ..mission.load import bundled_path, data_files

    try:
        path = bundled_path(name)
    except ValueError as exc:
        raise BadInput(exc) from None
    text = path.read_text(encoding="utf-8")
    files = data_files(tomllib.loads(text))
    if out is None:
        if files:  # the TOML alone does not validate without them
            click.echo(f"# It reads {', '.join(files)} beside this file: "
                       f"`dfswarm show {name} --out DIR` writes them all.")  # fmt: skip
        click.echo(text, nl=False)
        return
    from ..output.io import write_atomic

    targets = [(path, out / f"{name}.toml")]
    targets += [(path.parent / f, out / f) for f in files]
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out: {out} exists and is not a directory")
    taken = [str(dst) for _, dst in targets if dst.exists() or dst.is_symlink()]
    if taken and not overwrite:
        raise BadInput(f"--out: {taken[0]} already exists (--overwrite replaces it)")
    for _, dst in targets:
        dst.parent.mkdir(parents=True, exist_ok=True)
    for src, dst in targets[::-1]:  # the data first: the scenario last, once it can validate
        write_atomic(dst, functools.partial(_copy_bytes, src.read_bytes()))
    click.echo(f"{name}: wrote {', '.join(str(dst) for _, dst in targets)}")


def _copy_bytes(data: bytes, path: Path) -> None:
    path.write_bytes(data)


# The other commands, each in its own module (built on .common, never on this one): one line
# each, so that a new command is one module and one line here.
from . import compare, export, schema, sweep  # noqa: E402
from .comm_sweep import _command as _comm_sweep  # noqa: E402
from .live.command import serve  # noqa: E402
from .onboard import agent, fly, world  # noqa: E402

COMMANDS = [  # one line per command
    serve,
    _comm_sweep(),
    compare.command(),
    sweep.command(),
    schema.command(),
    export.command(),
    agent.command(),
    world.command(),
    fly.command(),
]
for _command in COMMANDS:
    main.add_command(_command)

if _SIGINT is not None:  # keep last (after every command's registration): Ctrl-C as usual
    signal.signal(signal.SIGINT, _SIGINT)

if __name__ == "__main__":  # pragma: no cover
    main()
