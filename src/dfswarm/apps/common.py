"""What every ``dfswarm`` command shares: exit codes, the one-line error handling, loading a
scenario as bad input, output-path checks, the progress bar, and Ctrl-C inside C callbacks.

Commands live in their own modules (``cli.py`` for the core ones, ``compare.py``,
``sweep.py``, ``live/command.py``, …) and build on this module only, so that no command module
imports another.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
EXIT_RUN_FAILED = 3
EXIT_CLUSTER = 4  # a Dask scheduler that does not answer, or went away (sweep)
EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 2."""


class RunFailed(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 3."""


class ClusterError(Exception):
    """Raised inside a command for a one-line ``error:`` (then ``note``, one more line, if
    any) and exit status 4: the cluster could not be reached or went away."""

    def __init__(self, message: str, note: str = "") -> None:
        super().__init__(message)
        self.note = note


def one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())


def handled(func: Callable[..., Any]) -> Callable[..., Any]:
    """Bad input → ``error: ...`` (exit 2), a failed run → exit 3, an unwritable output →
    exit 1, a cluster unreachable or lost → exit 4, Ctrl-C → exit 130; never a traceback
    (``DFSWARM_DEBUG=1`` shows one)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from ..output.io import OutputError

        old_term = terminate_like_ctrl_c()
        try:
            out = func(*args, **kwargs)
            if _interrupt_pending:  # Ctrl-C came inside a C callback; the work is complete
                raise KeyboardInterrupt
            return out
        except (BadInput, OutputError) as exc:
            click.echo(f"error: {one_line(exc)}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except RunFailed as exc:
            click.echo(f"error: the run failed: {one_line(exc)}", err=True)
            sys.exit(EXIT_RUN_FAILED)
        except ClusterError as exc:
            click.echo(f"error: {one_line(exc)}", err=True)
            if exc.note:
                click.echo(" ".join(exc.note.split()), err=True)
            sys.exit(EXIT_CLUSTER)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except OSError as exc:
            where = f" {exc.filename}" if exc.filename else ""
            click.echo(f"error: cannot write{where}: {exc.strerror or one_line(exc)}", err=True)
            sys.exit(EXIT_WRITE_FAILED)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except Exception as exc:  # a bug: still one line, unless asked for the traceback
            if os.environ.get("DFSWARM_DEBUG"):
                raise
            click.echo(
                f"error: internal error ({type(exc).__name__}: {one_line(exc)}); "
                "DFSWARM_DEBUG=1 shows the traceback",
                err=True,
            )
            sys.exit(EXIT_WRITE_FAILED)
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)

    return wrapper


def terminate_like_ctrl_c():
    """SIGTERM (kill, a batch system) cleans up like Ctrl-C; returns the previous handler."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, stop)
    except ValueError:  # not the main thread
        return None


def check_out_dir(out: Path) -> None:
    """Refuse, before any work, a place that cannot become a directory (for outputs that are
    filled step by step and resumed, such as a sweep's; a run directory uses
    :func:`dfswarm.output.io.check_output_dir`)."""
    if not str(out).strip():
        raise BadInput("--out: the output directory name is empty")
    if out.is_symlink() and not out.exists():
        raise BadInput(f"{out}: is a dangling symbolic link")
    if out.exists() and not out.is_dir():
        raise BadInput(f"{out}: exists and is not a directory")
    parent = Path(os.path.abspath(out))
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise BadInput(f"{out}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BadInput(f"{out}: {parent} is not writable")


def load(scenario: str):
    """Load and validate a scenario (bundled name or path); any problem is bad input."""
    from ..mission.load import load_scenario

    try:
        return load_scenario(scenario)
    except (ValueError, OSError) as exc:  # ScenarioError is a ValueError
        raise BadInput(exc) from None


def out_path(ctx, param, value):
    """``--out``: the raw string must name something (``--out ""`` is not the current dir)."""
    if value is None:
        return None
    if not str(value).strip():
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return Path(value)


def kernels_compiled() -> bool:
    """Whether Numba's cache already holds dfswarm's compiled kernels."""
    from importlib.util import find_spec

    spec = find_spec("dfswarm.core.kernels")
    where = [Path(spec.origin).parent / "__pycache__"] if spec and spec.origin else []
    if os.environ.get("NUMBA_CACHE_DIR"):
        where.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    where.append(Path.home() / ".cache" / "numba")  # used when the package is read-only
    return any(any(d.rglob("kernels.*.nbi")) for d in where if d.is_dir())


class Progress:
    """A tqdm bar on stderr, for ``simulate(progress=...)``."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.bar: Any = None  # a tqdm bar, made at the first step (tqdm imported then)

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


class ProgressLines:
    """Progress as plain lines on stderr, for when it is not a terminal (a log file, CI, a
    batch job), where a bar would be noise: a line at the first call, at each further tenth
    of the total (``parts``) or after ``every_s`` seconds, whichever comes first, and at the
    end. Called as ``(done, total)``."""

    def __init__(self, label: str, unit: str, parts: int = 10, every_s: float = 10.0) -> None:
        self.label, self.unit, self.parts, self.every_s = label, unit, parts, every_s
        self.start = time.monotonic()
        self.part, self.next_t = -1, self.start + every_s

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        part = done * self.parts // total if total else self.parts
        if done < total and part <= self.part and now < self.next_t:
            return
        pct = 100 * done // total if total else 100
        click.echo(f"{self.label}: {done}/{total} {self.unit} ({pct} %), "
                   f"{now - self.start:.0f} s", err=True)  # fmt: skip
        self.part, self.next_t = part, now + self.every_s


_interrupt_pending: list[bool] = []  # a Ctrl-C swallowed by a C callback, still to act on


def interrupt_in_callback(unraisable) -> None:
    """A Ctrl-C (or SIGTERM) that lands inside a C callback — Numba's compiler and its code
    cache call back into Python — is swallowed there, and Python would print a traceback as
    an 'ignored' exception. Remember it instead: the run stops at its next step
    (:func:`interruptible`), or the command at its end, like any Ctrl-C (exit 130)."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        _interrupt_pending.append(True)
        return
    if llvmlite_debris(unraisable):
        return
    sys.__unraisablehook__(unraisable)


def llvmlite_debris(unraisable) -> bool:
    """A Ctrl-C that interrupts Numba's compiler can leave an llvmlite object half-built, whose
    finalizer then fails ("'PassBuilder' object has no attribute '_as_parameter_'", seen in the
    SIGINT test): debris of the interrupted compile, nothing to report."""
    owner = getattr(unraisable, "object", None)
    module = getattr(owner, "__module__", None) or ""
    return module.startswith("llvmlite.") and unraisable.exc_type is AttributeError


def interruptible(progress: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
    """``simulate``'s progress callback that also acts on a swallowed Ctrl-C."""

    def call(step: int, steps: int) -> None:
        if _interrupt_pending:
            raise KeyboardInterrupt
        if progress is not None:
            progress(step, steps)

    return call
