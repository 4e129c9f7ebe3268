"""The ``dfswarm`` command: parse arguments, call the public API, report in one line.

Exit status: 0 ok; 2 bad input (a scenario that does not load, an output path that cannot be
used, a run that would not fit in memory), one line on stderr ``error: <message>``, nothing
written; 3 a run that went wrong (a non-finite cost, command or position), nothing kept;
1 an output that could not be written (a full disk); 130 interrupted (Ctrl-C). A run
directory is complete or untouched (see :func:`dfswarm.output.io.run_directory`).
"""

from __future__ import annotations

import signal
import sys


def _interrupted_while_starting(signum, frame):  # Ctrl-C during the imports: no traceback
    sys.stderr.write("interrupted\n")
    raise SystemExit(130)


try:  # restored at the end of this module
    _SIGINT = signal.signal(signal.SIGINT, _interrupted_while_starting)
except ValueError:  # imported outside the main thread
    _SIGINT = None

import functools  # noqa: E402
import os  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import click  # noqa: E402

from ..sim.laws import LAWS  # noqa: E402

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
EXIT_RUN_FAILED = 3
EXIT_INTERRUPTED = 130


class _BadInput(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 2."""


class _RunFailed(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 3."""


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())


def _handled(func: Callable[..., Any]) -> Callable[..., Any]:
    """Bad input → ``error: ...`` (exit 2), a failed run → exit 3, an unwritable output →
    exit 1, Ctrl-C → exit 130; never a traceback (``DFSWARM_DEBUG=1`` shows one)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from ..output.io import OutputError

        old_term = _terminate_like_ctrl_c()
        try:
            out = func(*args, **kwargs)
            if _interrupt_pending:  # Ctrl-C came inside a C callback; the work is complete
                raise KeyboardInterrupt
            return out
        except (_BadInput, OutputError) as exc:
            click.echo(f"error: {_one_line(exc)}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except _RunFailed as exc:
            click.echo(f"error: the run failed: {_one_line(exc)}", err=True)
            sys.exit(EXIT_RUN_FAILED)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except OSError as exc:
            where = f" {exc.filename}" if exc.filename else ""
            click.echo(f"error: cannot write{where}: {exc.strerror or _one_line(exc)}", err=True)
            sys.exit(EXIT_WRITE_FAILED)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except Exception as exc:  # a bug: still one line, unless asked for the traceback
            if os.environ.get("DFSWARM_DEBUG"):
                raise
            click.echo(
                f"error: internal error ({type(exc).__name__}: {_one_line(exc)}); "
                "DFSWARM_DEBUG=1 shows the traceback",
                err=True,
            )
            sys.exit(EXIT_WRITE_FAILED)
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)

    return wrapper


def _terminate_like_ctrl_c():
    """SIGTERM (kill, a batch system) cleans up like Ctrl-C; returns the previous handler."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread
        return None


def _check_out_dir(out: Path) -> None:
    """Refuse, before any work, a place that cannot become a directory (for outputs that are
    filled step by step and resumed, such as a sweep's; a run directory uses
    :func:`dfswarm.output.io.check_output_dir`)."""
    if not str(out).strip():
        raise _BadInput("--out: the output directory name is empty")
    if out.is_symlink() and not out.exists():
        raise _BadInput(f"{out}: is a dangling symbolic link")
    if out.exists() and not out.is_dir():
        raise _BadInput(f"{out}: exists and is not a directory")
    parent = Path(os.path.abspath(out))
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise _BadInput(f"{out}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _BadInput(f"{out}: {parent} is not writable")


def _load(scenario: str):
    """Load and validate a scenario (bundled name or path); any problem is bad input."""
    from ..mission.load import load_scenario

    try:
        return load_scenario(scenario)
    except (ValueError, OSError) as exc:  # ScenarioError is a ValueError
        raise _BadInput(exc) from None


def _out_path(ctx, param, value):
    """``--out``: the raw string must name something (``--out ""`` is not the current dir)."""
    if value is None:
        return None
    if not str(value).strip():
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return Path(value)


def _kernels_compiled() -> bool:
    """Whether Numba's cache already holds dfswarm's compiled kernels."""
    from importlib.util import find_spec

    spec = find_spec("dfswarm.core.kernels")
    where = [Path(spec.origin).parent / "__pycache__"] if spec and spec.origin else []
    if os.environ.get("NUMBA_CACHE_DIR"):
        where.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    where.append(Path.home() / ".cache" / "numba")  # used when the package is read-only
    return any(any(d.rglob("kernels.*.nbi")) for d in where if d.is_dir())


class _Progress:
    """A tqdm bar on stderr, for ``simulate(progress=...)``."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.bar = None

    def __call__(self, step: int, steps: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=steps,
                desc=self.label,
                unit="step",
                file=sys.stderr,
                leave=False,
                dynamic_ncols=True,
            )
        self.bar.update(step - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dfswarm", prog_name="dfswarm")
def main() -> None:
    """Cooperative control of swarms with descriptor functions."""
    sys.unraisablehook = _interrupt_in_callback


_interrupt_pending: list[bool] = []  # a Ctrl-C swallowed by a C callback, still to act on


def _interrupt_in_callback(unraisable) -> None:
    """A Ctrl-C (or SIGTERM) that lands inside a C callback — Numba's compiler and its code
    cache call back into Python — is swallowed there, and Python would print a traceback as
    an 'ignored' exception. Remember it instead: the run stops at its next step
    (:func:`_interruptible`), or the command at its end, like any Ctrl-C (exit 130)."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        _interrupt_pending.append(True)
        return
    if _llvmlite_debris(unraisable):
        return
    sys.__unraisablehook__(unraisable)


def _llvmlite_debris(unraisable) -> bool:
    """A Ctrl-C that interrupts Numba's compiler can leave an llvmlite object half-built, whose
    finalizer then fails ("'PassBuilder' object has no attribute '_as_parameter_'", seen in the
    SIGINT test): debris of the interrupted compile, nothing to report."""
    owner = getattr(unraisable, "object", None)
    module = getattr(owner, "__module__", None) or ""
    return module.startswith("llvmlite.") and unraisable.exc_type is AttributeError


def _interruptible(progress: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
    """``simulate``'s progress callback that also acts on a swallowed Ctrl-C."""

    def call(step: int, steps: int) -> None:
        if _interrupt_pending:
            raise KeyboardInterrupt
        if progress is not None:
            progress(step, steps)

    return call


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    required=True,
    callback=_out_path,
    help="Output directory (summary.json, trajectory.nc, figure.png).",
)
@click.option(
    "--law",
    type=click.Choice(LAWS),
    default=None,
    help="Override every group's control law (keeping its gains).",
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
@_handled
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
) -> None:
    """Simulate SCENARIO (a bundled name or a TOML file) and save the result in --out."""
    from ..output.budget import check_budget
    from ..output.io import check_output_dir, run_directory, write_result_files
    from ..sim.simulate import simulate
    from ..sim.simulator import SimulationError

    sc = _load(scenario)
    if duration is not None and 0 < duration < sc.dt:
        raise _BadInput(f"--duration: {duration:g} is shorter than the time step dt = {sc.dt:g}")
    check_output_dir(out, overwrite)
    if animate == "mp4":
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            raise _BadInput("--animate mp4 needs the ffmpeg program on the PATH (or --animate gif)")
    try:
        note = check_budget(sc, duration=duration, force=force)
    except ValueError as exc:
        raise _BadInput(exc) from None
    talk = not quiet
    if talk and note:
        click.echo(note, err=True)
    if talk and backend == "fast" and not _kernels_compiled():
        click.echo("compiling the numerical kernels (first run only, cached afterwards)", err=True)
    with run_directory(out, overwrite=overwrite) as stage:
        progress = _Progress(sc.name) if talk and sys.stderr.isatty() else None
        try:
            result = simulate(sc, law=law, backend=backend, duration=duration,
                              progress=_interruptible(progress))  # fmt: skip
        except SimulationError as exc:
            raise _RunFailed(exc) from None
        except ValueError as exc:  # the file was validated: only --duration can be refused here
            if duration is None:
                raise
            raise _BadInput(f"--duration: {exc}") from None
        finally:
            if progress is not None:
                progress.close()
        if talk and not no_figure and (result.positions.shape[1] > 2000 or sc.grid.size > 4e6):
            n, (nx, ny) = result.positions.shape[1], sc.grid.shape
            click.echo(f"drawing the figure ({n:,} agents, {nx} x {ny} cells)", err=True)
        write_result_files(result, stage, figure=not no_figure)
        if animate:
            from ..output.animate import animate as _animate

            _animate(result, stage / f"animation.{animate}", progress=talk)
    click.echo(
        f"{sc.name}: final cost {result.cost[-1]:.6g} (initial {result.cost[0]:.6g}), "
        f"{result.steps} steps{' (stopped early)' if result.stopped_early else ''}, "
        f"{result.wall_time_s:.2f} s -> {out}"
    )


@main.command()
@click.argument("scenario")
@_handled
def validate(scenario: str) -> None:
    """Check SCENARIO (a bundled name or a TOML file) without running it."""
    sc = _load(scenario)
    nx, ny = sc.grid.shape
    n, m = sc.n_agents, len(sc.tasks)
    counts = f"{n} agent{'s' * (n != 1)}, {m} task{'s' * (m != 1)}"
    click.echo(f"{scenario}: ok ({counts}, grid {nx} x {ny})")


@main.command(name="list")
@_handled
def list_() -> None:
    """List the bundled scenarios with their one-line description."""
    from ..mission.load import bundled_description, bundled_scenarios

    names = list(bundled_scenarios())
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            first = bundled_description(name)
        except (ValueError, OSError) as exc:
            first = f"(invalid: {_one_line(exc)})"
        click.echo(f"{name:<{width}}  {first}".rstrip())


@main.command()
@click.argument("names", nargs=-1)
@click.option(
    "--out",
    "out",
    required=True,
    callback=_out_path,
    help="Output directory (one folder per figure + REPRODUCTION.md).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@click.option("--overwrite", is_flag=True, help="Replace the reproduction already in --out.")
@_handled
def reproduce(names: tuple[str, ...], out: Path, quiet: bool, overwrite: bool) -> None:
    """Re-run the paper's figures (NAMES, or all of them) and write REPRODUCTION.md."""
    from ..output.io import run_directory
    from ..paper.reproduce import reproduce as _reproduce

    with run_directory(out, overwrite=overwrite) as stage:
        try:  # no names, or "all": every figure (reproduce.figure_names decides)
            report = _reproduce(list(names) or None, stage, quiet=quiet)
        except (ValueError, LookupError) as exc:  # an unknown name, a scenario that fails
            raise _BadInput(exc) from None
    click.echo(f"reproduction report: {out / Path(report).name}")


@main.command()
@click.option("--json", "json_out", is_flag=True, help="Print the results as JSON.")
@click.option(
    "--plot",
    callback=_out_path,
    default=None,
    help="Write a scaling plot to this file (PNG).",
)
@click.option("--quick", is_flag=True, help="A reduced set of cases.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Cores for the all-cores column (default: every core).")  # fmt: skip
@_handled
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
@_handled
def show(name: str) -> None:
    """Print the bundled scenario NAME's TOML (a file to start from: dfswarm show example)."""
    from ..mission.load import bundled_path

    try:
        path = bundled_path(name)
    except ValueError as exc:
        raise _BadInput(exc) from None
    click.echo(path.read_text(encoding="utf-8"), nl=False)


from .live.command import serve  # noqa: E402  (its own module: the live interface)

main.add_command(serve)

from .comm_sweep import _command as _comm_sweep  # noqa: E402  (its own module)

main.add_command(_comm_sweep())

from . import compare, sweep  # noqa: E402  (their commands are built with the helpers above)

main.add_command(compare.command()), main.add_command(sweep.command())

if _SIGINT is not None:  # keep last (after every command's registration): Ctrl-C as usual
    signal.signal(signal.SIGINT, _SIGINT)

if __name__ == "__main__":  # pragma: no cover
    main()
