"""A sweep's runs on a Dask cluster, through the losses a shared cluster meets.

A run's *result* is what :func:`dfswarm.apps.sweep.run_one` returns (``ok``, or ``failed``
with its own one-line error): it is handed to ``on_result`` and never run again. A run that
did not finish because of the cluster — its future cancelled when the connection to the
scheduler was lost, its workers killed past Dask's retries — is *not* a result: nothing is
handed on for it, and the next attempt runs it. When the scheduler is lost, the runs in flight
go back to the queue and the sweep waits up to ``reconnect`` seconds for a scheduler to answer
at the same address, then goes on there; otherwise :class:`ClusterLost`.

Dask's own log lines (and warnings) go to a file (``OUT/dask.log``), never to the terminal:
:func:`dask_log`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from ..output.sweep_table import EXTRA_HINT  # the one wording of the [sweep] extra's hint

CONNECT_TIMEOUT_S = 5.0  # a scheduler that has not answered by then is not there
RECONNECT_S = 30.0  # how long a lost scheduler has to come back
MIN_IN_FLIGHT = 64  # runs submitted ahead of the results (at least 4 per worker thread)
REFRESH_S = 30.0  # how often the worker threads are counted again (clusters that grow)
LOGGERS = ("distributed", "tornado", "asyncio", "bokeh", "py.warnings")  # -> dask.log


class ClusterLost(RuntimeError):
    """The cluster could not be reached, or went away, before every run was done. The runs
    it had not finished have no file; running the sweep again runs them.

    ``scheduler``: the address; ``done`` and ``left``: runs with and without a result;
    ``reason``: what happened (one line); ``log``: a one-line summary of Dask's log, or ''.
    """

    def __init__(self, scheduler: str, reason: str, done: int = 0, left: int = 0,
                 log: str = "") -> None:  # fmt: skip
        super().__init__(reason)
        self.scheduler, self.reason, self.log = scheduler, reason, log
        self.count(done, left)

    def count(self, done: int, left: int) -> None:
        """Set the runs done and left (and so the message)."""
        self.done, self.left = done, left
        what = f": {done} of {done + left} runs done, {left} left" if done or left else ""
        self.args = (self.reason + what,)


def distributed_module() -> ModuleType:
    try:
        import distributed
    except ImportError:
        raise ImportError(f"dfswarm sweep needs Dask distributed ({EXTRA_HINT})") from None
    return distributed


SCHEMES = ("tcp", "tls", "ws", "wss")  # the transports a scheduler listens on across machines


def check_address(address: str) -> str:
    """A scheduler address Dask can parse (``tcp://host:port``, ``host:port``); ValueError
    naming the problem otherwise. Checked before anything runs, unlike its reachability."""
    from distributed.comm.addressing import normalize_address, parse_address, parse_host_port

    address = normalize_address(address)
    scheme, loc = parse_address(address)
    if scheme not in SCHEMES:
        raise ValueError(f"unsupported address scheme {scheme!r} (use "
                         f"{', '.join(s + '://' for s in SCHEMES)})")  # fmt: skip
    _, port = parse_host_port(loc)
    if not 0 < port < 65536:
        raise ValueError(f"port {port} is not between 1 and 65535")
    return address


def local_cluster(workers: int | None = None, processes: bool = True) -> Any:
    """A LocalCluster of single-threaded workers, one per CPU by default, tuned for many short
    simulations: the workers' statistical profiler is off (it samples every 10 ms), and they
    keep glibc's own memory-trimming threshold instead of Dask's 64 KiB, which returned every
    freed field array to the OS and made the same run take about 1.6x the CPU time (both
    measured on this 2-CPU machine, same runs, same process count)."""
    import dask

    distributed = distributed_module()
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    settings = {
        "distributed.worker.profile.enabled": False,
        "distributed.nanny.pre-spawn-environ": environ,
    }
    with dask.config.set(settings):
        return distributed.LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
            # no dashboard, but the scheduler's HTTP routes still listen: on a free port, not
            # on 8787 (taken by any other Dask on the machine, which made a warning)
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        )


def connect(address: Any, timeout: float = CONNECT_TIMEOUT_S) -> Any:
    """A Client of the scheduler at ``address`` (or of a cluster object); ClusterLost if no
    scheduler answers within ``timeout`` seconds."""
    distributed = distributed_module()
    name = getattr(address, "scheduler_address", address)
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError):  # refused, no route, no such host: Dask retried till timeout
        reason = f"no Dask scheduler answers at {name} (tried for {timeout:g} s)"
    except Exception as exc:  # e.g. tls:// without Dask's TLS settings
        reason = f"cannot connect to the Dask scheduler at {name} ({type(exc).__name__}: {exc})"
        _drop_frames(exc)
    raise ClusterLost(name, " ".join(reason.split()))


def _drop_frames(exc: BaseException | None) -> None:
    """Free the frames of a failed ``Client(...)``, so that the half-made Client goes now,
    inside :func:`dask_log` (its ``__del__`` may fail, printing at exit otherwise)."""
    import gc

    while exc is not None:
        exc.__traceback__ = None
        exc = exc.__cause__ or exc.__context__
    gc.collect()


# --------------------------------------------------------------------------- Dask's log
class _Log(logging.Handler):
    """Every record into ``path`` (appended; nothing if ``path`` is None), counted, the last
    warning kept for the one-line summary."""

    def __init__(self, path: Path | None) -> None:
        super().__init__(logging.DEBUG)
        self.setFormatter(logging.Formatter("%(asctime)s - %(name)s - %(levelname)s - %(message)s"))
        self.path, self.lines, self.warnings, self.last = path, 0, 0, ""
        self._fh: Any = None
        self._held: list[str] | None = [] if path is None else None

    def write_to(self, path: Path) -> None:
        """From now on into ``path``, starting with the lines held so far (the sweep's
        directory is made only once the cluster answers: an unreachable one writes nothing)."""
        self.path, held, self._held = path, self._held or [], None
        for text in held:
            self._write(text)

    def _write(self, text: str) -> None:
        if self._held is not None:
            self._held.append(text)
        elif self.path is not None:
            if self._fh is None:
                self._fh = self.path.open("a", encoding="utf-8")
            self._fh.write(text + "\n")
            self._fh.flush()

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = self.format(record)
            self._write(text)
            self.lines += text.count("\n") + 1
            if record.levelno >= logging.WARNING:
                self.warnings += 1
                said = " ".join(record.getMessage().split())
                self.last = said[:160] or self.last  # some are an empty line and a traceback
        except Exception:  # a log line that cannot be written must not stop the sweep
            self.handleError(record)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        super().close()

    def summary(self) -> str:
        if not self.lines:
            return ""
        where = f" in {self.path}" if self.path is not None and self._held is None else ""
        n = self.warnings
        what = f"{n} warning or error" if n == 1 else f"{n} warnings or errors"
        last = f"; last: {self.last}" if self.last else ""
        return f"Dask's log: {self.lines} lines{where} ({what}{last})"


@contextlib.contextmanager
def dask_log(path: Path | None = None) -> Iterator[_Log]:
    """Dask's (and asyncio's, tornado's) log records and Python warnings go to ``path``
    instead of stderr while the block runs (None: held, until ``.write_to(path)``, or
    dropped); yields the handler (``.summary()``: one line)."""
    handler = _Log(path)
    saved = []
    # Dask gives some of its loggers their own stderr handler (distributed.client, ...)
    known = [n for n, lg in logging.root.manager.loggerDict.items()
             if isinstance(lg, logging.Logger) and (lg.handlers or not lg.propagate)]  # fmt: skip
    for name in {*LOGGERS, *(n for n in known if n.split(".")[0] in LOGGERS)}:
        lg = logging.getLogger(name)
        saved.append((lg, lg.handlers[:], lg.propagate))
        lg.handlers, lg.propagate = [handler], False
    logging.captureWarnings(True)
    unraisable = sys.unraisablehook

    def hook(u: Any) -> None:  # e.g. a half-made Client that fails to close in its __del__
        if getattr(type(u.object), "__module__", "").split(".")[0] in LOGGERS:
            logging.getLogger("distributed").error("%s", u.err_msg or "unraisable",
                                                   exc_info=(u.exc_type, u.exc_value,
                                                             u.exc_traceback))  # fmt: skip
        else:
            unraisable(u)

    sys.unraisablehook = hook
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            yield handler
    finally:
        sys.unraisablehook = unraisable
        logging.captureWarnings(False)
        for lg, handlers, propagate in saved:
            lg.handlers, lg.propagate = handlers, propagate
        handler.close()


# --------------------------------------------------------------------------- the runs
Task = tuple[str, Callable[[], tuple[Any, ...]]]  # run id, the arguments of run_one (made late)


def run_all(client: Any, address: str, tasks: list[Task], run: Callable[..., Any],
            on_result: Callable[[str, dict[str, Any]], None], *,
            reconnect: float = RECONNECT_S, notify: Callable[[str], None] | None = None,
            log: _Log | None = None) -> None:  # fmt: skip
    """Run ``run(*args)`` for every task on ``client``'s cluster, ``on_result(id, record)`` as
    each result arrives; at most max(64, 4 x worker threads) runs are submitted ahead, so that
    the client holds few scenarios and a lost scheduler loses few submissions. Closes
    ``client`` at the end. ClusterLost (with the counts) if runs are left without a result."""
    pending: deque[Task] = deque(tasks)
    not_done: dict[str, str] = {}  # run id -> the cluster's error (not the run's)
    total = len(tasks)
    try:
        while pending:
            if not _drain(client, run, pending, on_result, not_done):
                break
            client = _reconnect(client, address, reconnect, notify)
            if notify is not None:
                notify(f"the scheduler {address} answers again; {len(pending)} runs to go")
    except ClusterLost as exc:
        exc.count(total - len(pending) - len(not_done), len(pending) + len(not_done))
        exc.log = log.summary() if log is not None else ""
        raise
    finally:
        with contextlib.suppress(Exception):  # a client whose scheduler is gone
            client.close(timeout=2)
    if not_done:
        first = next(iter(not_done.values()))
        left = len(not_done)
        runs = "1 run" if left == 1 else f"{left} runs"
        raise ClusterLost(address, f"{runs} did not finish on the cluster at {address} "
                          f"({first})", total - left, left,
                          log.summary() if log is not None else "")  # fmt: skip


def _drain(client: Any, run: Callable[..., Any], pending: deque[Task],
           on_result: Callable[[str, dict[str, Any]], None],
           not_done: dict[str, str]) -> bool:  # fmt: skip
    """Submit and collect until ``pending`` is empty (False) or the connection to the
    scheduler is lost (True: what was in flight is back at the front of ``pending``)."""
    distributed = distributed_module()
    from .common import one_line

    in_flight: dict[Any, Task] = {}
    results = distributed.as_completed(loop=client.loop)
    threads = [_threads(client), time.monotonic()]

    def top_up() -> None:
        if time.monotonic() - threads[1] > REFRESH_S and client.status == "running":
            threads[:] = [_threads(client) or threads[0], time.monotonic()]
        while pending and len(in_flight) < max(MIN_IN_FLIGHT, 4 * threads[0]):
            task = pending.popleft()
            fut = client.submit(run, *task[1](), key=f"dfswarm-run-{task[0]}", pure=False)
            in_flight[fut] = task
            results.add(fut)

    top_up()
    for fut in results:
        task = in_flight.pop(fut)
        try:
            rec = fut.result()
        except distributed.client.FutureCancelledError as exc:
            if exc.reason == "scheduler-connection-lost":
                # results not collected yet are lost too (the client cancels every future)
                pending.extendleft(reversed([task, *in_flight.values()]))
                return True
            not_done[task[0]] = one_line(exc)
        except Exception as exc:  # e.g. KilledWorker: every worker it ran on died
            not_done[task[0]] = f"{type(exc).__name__}: {one_line(exc)}"
        else:
            on_result(task[0], rec)
        top_up()
    return False


def _threads(client: Any) -> int:
    try:
        return int(sum(client.nthreads().values()))
    except Exception:  # the scheduler is going away; the next loss is seen by the futures
        return 0


def _reconnect(client: Any, address: str, grace: float,
               notify: Callable[[str], None] | None) -> Any:  # fmt: skip
    """A client of a scheduler answering at ``address`` within ``grace`` seconds of the loss
    (the old one if it reconnected by itself); ClusterLost otherwise."""
    deadline = time.monotonic() + grace
    if notify is not None:
        notify(f"lost the Dask scheduler {address}; waiting up to {grace:g} s for it to return")
    if client.status == "running":  # the client found it again already
        return client
    with contextlib.suppress(Exception):
        client.close(timeout=2)
    remaining = deadline - time.monotonic()
    if remaining > 0:
        with contextlib.suppress(ClusterLost):
            return connect(address, timeout=remaining)
    raise ClusterLost(address, f"lost the Dask scheduler {address}, not back within {grace:g} s")
