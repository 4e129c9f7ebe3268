"""What every ``dfswarm`` command shares: exit codes, the one-line error handling, loading a
scenario as bad input, output-path checks, the progress bar, and Ctrl-C inside C callbacks.

Commands live in their own modules (``cli.py`` for the core ones, ``compare.py``,
``sweep.py``, ``live/command.py``, …) and build on this module only, so that no command module
imports another.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..output.text import printable

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
EXIT_RUN_FAILED = 3
EXIT_CLUSTER = 4  # a Dask scheduler that does not answer, or went away (sweep)
EXIT_INTERNAL = 70  # a bug in dfswarm (sysexits' EX_SOFTWARE), never a bad input or a full disk
EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 2."""


class ClusterError(Exception):
    """Raised inside a command for a one-line ``error:`` (then ``note``, one more line, if
    any) and exit status 4: the cluster could not be reached or went away."""

    def __init__(self, message: str, note: str = "") -> None:
        super().__init__(message)
        self.note = note


class RunFailed(Exception):
    """Raised inside a command for a one-line ``error:`` and exit status 3."""


def one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return printable(" ".join(text.split()))


def _warning_line(seen: set[str]):
    """``warnings.showwarning`` for a command: each distinct warning once, as one line
    ``warning: ...`` without the source path and line that Python would print."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = printable(" ".join(str(message).split())) or category.__name__
        if text not in seen:
            seen.add(text)
            click.echo(f"warning: {text}", err=True)

    return show


def handled(func: Callable[..., Any]) -> Callable[..., Any]:
    """Bad input → ``error: ...`` (exit 2), a failed run → exit 3, an unwritable output →
    exit 1, a cluster unreachable or lost → exit 4, Ctrl-C → exit 130, a bug → exit 70;
    never a traceback (``DFSWARM_DEBUG=1`` shows one) and never a raw warning (each distinct
    one is a line ``warning: ...``)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings():  # restores showwarning when the command ends
            warnings.showwarning = _warning_line(set())
            return _handle(func, args, kwargs)

    return wrapper


def _handle(func: Callable[..., Any], args: Any, kwargs: Any) -> Any:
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
            click.echo(printable(" ".join(exc.note.split())), err=True)
        sys.exit(EXIT_CLUSTER)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except OSError as exc:
        where = f" {printable(str(exc.filename))}" if exc.filename else ""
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
        sys.exit(EXIT_INTERNAL)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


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


def check_duration(duration: float, dt: float) -> None:
    """``--duration``: finite, at least one time step, at most MAX_STEPS of them."""
    from ..sim.simulator import MAX_STEPS

    if not math.isfinite(duration):
        raise BadInput(f"--duration: must be a finite number of seconds (got {duration:g})")
    if 0 < duration < dt:
        raise BadInput(f"--duration: {duration:g} is shorter than the time step dt = {dt:g}")
    if duration / dt > MAX_STEPS:
        raise BadInput(
            f"--duration: {duration:g} s would take {duration / dt:.3g} steps of dt = {dt:g} "
            f"(at most {MAX_STEPS:,})"
        )


def refuse_dead_start(scenario: Any, **simulator: Any) -> Any:
    """Build the run's :class:`Simulator` and refuse (bad input) a mission whose cost cannot
    guide anyone at t = 0 (:func:`dfswarm.mission.start.check_start`); returns the simulator."""
    from ..mission.start import check_start
    from ..sim.simulator import Simulator

    sim = Simulator(scenario, **simulator)
    try:
        check_start(sim)
    except ValueError as exc:
        raise BadInput(exc) from None
    return sim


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
    """Progress of one piece of work on stderr: ``simulate(progress=...)``'s callback, or any
    loop's (``update()``).

    On a terminal, a tqdm bar (erased when done). Elsewhere (a log file, CI, a batch
    scheduler) plain lines instead, ``label: 40 % (320/800 steps, 12 s)``, at most one per 10 %
    or per 10 s and none in the first 2 s (a quick job says nothing), then one at the end if
    any was written. ``Progress(label, unit="frame")``; ``enabled=False`` makes it silent;
    ``close()`` (or ``with``) ends it.
    """

    FRACTION = 0.1  # plain lines: at most one per 10 % ...
    SECONDS = 10.0  # ... or per 10 s, whichever comes first
    QUIET_START = 2.0  # s: nothing before this (a person does not wait that long)

    def __init__(self, label: str, *, unit: str = "step", total: int | None = None,
                 enabled: bool = True, stream: Any = None,
                 quiet_start: float | None = None) -> None:  # fmt: skip
        self.label, self.unit, self.total, self.enabled = label, unit, total, enabled
        if quiet_start is not None:  # a long job (a sweep) says where it is from the start
            self.QUIET_START = quiet_start
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _isatty(self.stream)
        self.bar: Any = None
        self.done = 0
        self.t0 = time.monotonic()
        self.last_line = -math.inf  # when the last plain line was written
        self.next_mark = self.FRACTION  # the fraction that earns the next plain line
        self.lines = 0
        self.last_done = -1

    def __call__(self, done: int, total: int) -> None:
        self.total = total
        self.update(done - self.done)

    def update(self, n: int = 1) -> None:
        if not self.enabled:
            return
        self.done += n
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, desc=self.label, unit=self.unit,
                                file=self.stream, leave=False, dynamic_ncols=True)  # fmt: skip
            self.bar.update(self.done - self.bar.n)
            return
        now = time.monotonic()
        if now - self.t0 < self.QUIET_START:
            return
        frac = self.done / self.total if self.total else 0.0
        if frac >= self.next_mark or now - self.last_line >= self.SECONDS:
            self._line(now)
            while self.next_mark <= frac:
                self.next_mark += self.FRACTION

    def _line(self, now: float) -> None:
        elapsed = f"{now - self.t0:.0f} s"
        units = f"{self.unit}s" if self.done != 1 else self.unit
        if self.total:
            share = f"{100 * self.done / self.total:.0f} %"
            what = f"{share} ({self.done:,}/{self.total:,} {units}, {elapsed})"
        else:
            what = f"{self.done:,} {units} ({elapsed})"
        print(f"{self.label}: {what}", file=self.stream, flush=True)
        self.last_line, self.last_done, self.lines = now, self.done, self.lines + 1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.enabled and self.lines and not self.tty and self.done != self.last_done:
            self._line(time.monotonic())  # the end, in a log that said where it was
        self.enabled = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def phase(label: str, *, enabled: bool = True, after: float = 2.0, stream: Any = None):
    """A step with no count to show (compiling, drawing, encoding): ``label ...`` on stderr
    once it has taken ``after`` seconds, and ``label: done (12 s)`` at its end if it said so;
    a quick step says nothing. Works on a terminal and in a log alike."""
    if not enabled:
        yield
        return
    out = stream if stream is not None else sys.stderr
    t0 = time.monotonic()
    said = threading.Event()

    def say() -> None:
        print(f"{label} ...", file=out, flush=True)
        said.set()

    timer = threading.Timer(after, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        if said.is_set():
            print(f"{label}: done ({time.monotonic() - t0:.0f} s)", file=out, flush=True)


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a file
        return False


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
