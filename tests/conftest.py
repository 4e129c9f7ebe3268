"""Tests that keep real time (processes at a fixed wall-clock rate, grace periods, timeouts)
run alone: with the suite spread over several workers (pytest-xdist), a `realtime` test waits
until the other workers' current tests end, and no other test starts while it runs, so that
another worker's compiled kernels do not take the cores its processes need. Every other test
holds a shared lock; a realtime test an exclusive one, taken through a turnstile so that the
shared holders cannot starve it (readers-writer lock with writer preference, by flock).

The tests that press Ctrl-C on a child process need SIGINT delivered: a test run started as a
background job of a non-interactive shell (``(pytest &)``) begins with SIGINT ignored, which
every process it starts inherits; a handler here is reset to the default at each ``exec``."""

from __future__ import annotations

import fcntl
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _lock_dir(config: pytest.Config) -> Path | None:
    """One directory per test run, shared by its workers; None when not under xdist."""
    uid = getattr(config, "workerinput", {}).get("testrunuid")
    if uid is None:
        return None
    d = Path(tempfile.gettempdir()) / f"dfswarm-tests-{uid}"
    d.mkdir(exist_ok=True)
    return d


@pytest.fixture(autouse=True)
def _realtime_alone(request: pytest.FixtureRequest) -> Iterator[None]:
    d = _lock_dir(request.config)
    if d is None:
        yield
        return
    alone = request.node.get_closest_marker("realtime") is not None
    with open(d / "turnstile", "a") as gate, open(d / "run", "a") as run:
        fcntl.flock(gate, fcntl.LOCK_EX)
        if alone:
            fcntl.flock(run, fcntl.LOCK_EX)  # the gate stays shut until this test ends
        else:
            fcntl.flock(gate, fcntl.LOCK_UN)
            fcntl.flock(run, fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(run, fcntl.LOCK_UN)
            if alone:
                fcntl.flock(gate, fcntl.LOCK_UN)


def pytest_sessionfinish(session: pytest.Session) -> None:
    d = _lock_dir(session.config)
    if d is not None:
        for name in ("turnstile", "run"):
            try:
                os.unlink(d / name)
            except FileNotFoundError:
                pass
