"""The ``dfswarm`` command: parse arguments, call the public API, report in one line.

Bad input (a scenario that does not load, an output path that cannot be used) is one line on
stderr, ``error: <message>``, exit status 2, and nothing is written. Ctrl-C exits with 130;
results are written atomically, so an interrupted run leaves nothing that looks complete.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..sim.laws import LAWS

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
EXIT_INTERRUPTED = 130


class _BadInput(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 2."""


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())


def _handled(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn bad input into ``error: ...`` (exit 2) and Ctrl-C into exit 130, no traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except _BadInput as exc:
            click.echo(f"error: {_one_line(exc)}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)

    return wrapper


def _load(scenario: str):
    """Load and validate a scenario (bundled name or path); any problem is bad input."""
    from ..mission.load import load_scenario

    try:
        return load_scenario(scenario)
    except (ValueError, OSError) as exc:  # ScenarioError is a ValueError
        raise _BadInput(exc) from None


def _check_out_dir(out: Path) -> None:
    """Refuse, before running, an output path that cannot become a directory."""
    if out.exists() and not out.is_dir():
        raise _BadInput(f"{out}: exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise _BadInput(f"{out}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _BadInput(f"{out}: {parent} is not writable")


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


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(path_type=Path),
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
@_handled
def run(
    scenario: str,
    out: Path,
    law: str | None,
    duration: float | None,
    backend: str,
    quiet: bool,
    no_figure: bool,
) -> None:
    """Simulate SCENARIO (a bundled name or a TOML file) and save the result in --out."""
    from ..output.io import save_result
    from ..sim.simulate import simulate

    sc = _load(scenario)
    _check_out_dir(out)
    progress = None
    if not quiet and sys.stderr.isatty():
        progress = _Progress(sc.name)
    try:
        result = simulate(sc, law=law, backend=backend, duration=duration, progress=progress)
    except ValueError as exc:  # the file was validated: only --duration can be refused here
        if duration is None:
            raise
        raise _BadInput(f"--duration: {exc}") from None
    finally:
        if progress is not None:
            progress.close()
    try:
        save_result(result, out, figure=not no_figure)
    except OSError as exc:
        click.echo(f"error: cannot write {out}: {_one_line(exc)}", err=True)
        sys.exit(EXIT_WRITE_FAILED)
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
    from ..mission.load import bundled_scenarios, load_scenario

    names = list(bundled_scenarios())
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            notes = load_scenario(name).notes or ""
            first = notes.strip().splitlines()[0] if notes.strip() else ""
        except (ValueError, OSError) as exc:
            first = f"(invalid: {_one_line(exc)})"
        click.echo(f"{name:<{width}}  {first}".rstrip())


@main.command()
@click.argument("names", nargs=-1)
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(path_type=Path),
    help="Output directory (one folder per figure + REPRODUCTION.md).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@_handled
def reproduce(names: tuple[str, ...], out: Path, quiet: bool) -> None:
    """Re-run the paper's figures (NAMES, or all of them) and write REPRODUCTION.md."""
    from ..paper.reproduce import reproduce as _reproduce

    _check_out_dir(out)
    try:  # no names, or "all": every figure (reproduce.figure_names decides)
        report = _reproduce(list(names) or None, out, quiet=quiet)
    except (ValueError, LookupError) as exc:  # an unknown name, a scenario that fails to load
        raise _BadInput(exc) from None
    except OSError as exc:
        click.echo(f"error: cannot write {out}: {_one_line(exc)}", err=True)
        sys.exit(EXIT_WRITE_FAILED)
    click.echo(f"reproduction report: {report}")


@main.command()
@click.option("--json", "json_out", is_flag=True, help="Print the results as JSON.")
@click.option(
    "--plot",
    type=click.Path(path_type=Path),
    default=None,
    help="Write a scaling plot to this file.",
)
@click.option("--quick", is_flag=True, help="A reduced set of cases.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="Cores for the all-cores column (default: every core).")  # fmt: skip
@_handled
def bench(json_out: bool, plot: Path | None, quick: bool, threads: int | None) -> None:
    """Time dfswarm's control step against a dense NumPy step (every agent over every cell)."""
    from .bench import main as _bench

    extra = {} if threads is None else {"threads": threads}
    _bench(json_out=json_out, plot=plot, quick=quick, **extra)


if __name__ == "__main__":  # pragma: no cover
    main()
