"""dfswarm sweep on a real cluster of separate processes: a ``dask scheduler`` and a ``dask
worker`` started here on 127.0.0.1, the sweep itself a ``dfswarm sweep`` process; the
scheduler killed with SIGKILL mid-sweep, a Ctrl-C sent to a sweep's whole process group.
Every process is stopped by its pid; every wait has a deadline and waits for a line the
process prints (an event), not for a fixed time."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pa = pytest.importorskip("pyarrow.parquet")

pytestmark = [pytest.mark.slow, pytest.mark.realtime]

MISSION = """
[domain]
bounds = [[-5.0, 5.0], [-5.0, 5.0]]
spacing = 0.25
[footprints.s]
shape = "gaussian"
sigma = 0.5
radius = 1.0
[[agents]]
footprint = "s"
positions = [[-4.0, -4.0], [4.0, -4.0], [0.0, 4.0]]
[[targets]]
footprint = "s"
positions = [[-1.0, -1.0], [2.0, -2.0], [1.0, 3.0]]
[controller]
law = "switching"
[simulation]
dt = 0.05
duration = 1.0
"""

# 8 runs, one after another on one single-threaded worker (Dask runs the earlier submitted
# first); the first fails by itself (alpha = 1e9, the largest allowed, passes validation,
# then throws the agents out of any domain): a result, recorded as failed
SWEEP = """
base = "base.toml"
mode = "list"
duration = 20.0
[parameters]
controller.alpha = [1e9, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
seed = {range = 8}
"agents[0].positions" = {random = 3}
"""
N = 8
WAIT = 180  # s: the longest any single wait may take (a loaded 2-core machine)


class Proc:
    """A process started by the test; its stdout and stderr read line by line by threads,
    so that the test can wait for a line (with a deadline) and read everything at the end."""

    def __init__(self, *args: str, new_session: bool = False) -> None:
        self.p = subprocess.Popen(
            [sys.executable, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=new_session,
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._readers = [
            threading.Thread(target=self._read, args=(stream, into, tell), daemon=True)
            for stream, into, tell in ((self.p.stdout, self.out, False),
                                       (self.p.stderr, self.err, True))
        ]  # fmt: skip
        for t in self._readers:
            t.start()

    def _read(self, stream, into: list[str], tell: bool) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))
            if tell:
                self._lines.put(line.rstrip("\n"))
        if tell:
            self._lines.put(None)  # the process closed its stderr

    def wait_for(self, pattern: str, timeout: float = WAIT) -> str:
        """The first further stderr line matching ``pattern``; fails at the deadline."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self._lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail(f"no line matching {pattern!r} within {timeout} s:\n" + self.text())
            if line is None:
                pytest.fail(f"exited ({self.p.wait()}) before {pattern!r}:\n" + self.text())
            if re.search(pattern, line):
                return line

    def wait(self, timeout: float = WAIT) -> int:
        """Its exit status, once it has exited and its output is read to the end."""
        rc = self.p.wait(timeout)
        for t in self._readers:
            t.join(timeout)
        return rc

    def text(self) -> str:
        return "\n".join(self.out + self.err)

    def stop(self) -> None:
        """SIGTERM by pid, SIGKILL if it lingers."""
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(20)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(20)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def procs():
    started: list[Proc] = []
    yield started
    for p in reversed(started):
        p.stop()


def _cluster(procs: list[Proc], port: int) -> tuple[Proc, Proc]:
    """``dask scheduler`` on 127.0.0.1:port and one single-threaded ``dask worker``, each
    awaited until it says it is up."""
    sched = Proc("-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                 "--port", str(port), "--no-dashboard")  # fmt: skip
    procs.append(sched)
    sched.wait_for(r"Scheduler at:\s+tcp://127\.0\.0\.1:" + str(port))
    worker = Proc("-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                  "--nthreads", "1", "--no-nanny", "--no-dashboard",
                  "--host", "127.0.0.1")  # fmt: skip
    procs.append(worker)
    worker.wait_for(r"Registered to:")
    return sched, worker


def _sweep_cmd(f: Path, out: Path, *extra: str) -> list[str]:
    return ["-m", "dfswarm.apps.cli", "sweep", str(f), "--out", str(out), *extra]


@pytest.fixture
def sweep_file(tmp_path):
    (tmp_path / "base.toml").write_text(MISSION)
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP)
    return f


def _records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}


def _check_table(out: Path) -> None:
    """Every run once; all ok but the one that failed by itself."""
    table = pa.read_table(out / "table.parquet").to_pydict()
    assert len(table["id"]) == len(set(table["id"])) == N
    status = dict(zip(table["controller.alpha"], table["status"], strict=False))
    assert sorted(table["status"]) == ["failed"] + ["ok"] * (N - 1)
    assert status[1e9] == "failed"
    assert (out / "table.csv").read_text().count("\n") == N + 1


def _not_progress(lines: list[str]) -> list[str]:
    return [ln for ln in lines if not ln.startswith("sweep: ")]


def test_a_lost_scheduler_stops_the_sweep_and_the_same_command_finishes_it(
    sweep_file, tmp_path, procs
):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    out = tmp_path / "out"
    sched, worker = _cluster(procs, port)
    cmd = _sweep_cmd(sweep_file, out, "--scheduler", address, "--reconnect", "3")
    run = Proc(*cmd)
    procs.append(run)
    run.wait_for(rf"^sweep: \d+ % \(2/{N} runs")  # its 2nd result is written
    sched.p.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    sched.p.wait(WAIT)
    rc = run.wait()
    took = time.monotonic() - killed
    done = _records(out)
    assert rc == 4, run.text()
    # it waited the grace period for the scheduler, then stopped (a loaded machine: margin)
    assert 3 <= took < 3 + 60
    k = len(done)
    assert 2 <= k < N  # finished runs kept; the kill came mid-sweep
    err = "\n".join(run.err)
    assert "Traceback" not in err, err
    resume = f"dfswarm sweep {sweep_file} --out {out} --scheduler {address}"
    lost, error, summary = _not_progress(run.err)
    assert lost == f"lost the Dask scheduler {address}; waiting up to 3 s for it to return"
    assert error == (f"error: lost the Dask scheduler {address}, not back within 3 s: "
                     f"{k} of {N} runs done, {N - k} left; to resume: {resume}")  # fmt: skip
    said = re.fullmatch(rf"Dask's log: (\d+) lines in {re.escape(str(out))}/dask\.log \(.*\)",
                        summary)  # fmt: skip
    assert said, summary
    assert "CancelledError" not in "\n".join([*run.err[:-1]])  # but as Dask's last words
    # Dask's own complaints (which ones depends on timing: a traceback or only "failed to
    # reconnect") are kept out of the terminal, in the log the summary names
    # (the workers' stderr may be appended to it too: not counted)
    log = (out / "dask.log").read_text()
    assert int(said[1]) >= 1 and " - distributed." in log
    assert not (out / "table.parquet").exists()
    # the run that failed by itself is among the results, recorded as failed
    (failed,) = [r for r in done.values() if r["status"] == "failed"]
    assert failed["params"]["controller.alpha"] == 1e9 and "SimulationError" in failed["error"]
    assert worker.p.wait(WAIT) is not None  # a worker ends when its scheduler is gone

    # a new scheduler at the same address: the same command runs what is left, nothing again
    before = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    _cluster(procs, port)
    again = Proc(*cmd)
    procs.append(again)
    assert again.wait() == 0, again.text()
    assert again.out == [f"{N} runs ({k} done before, {N - k} now, 1 failed) -> "
                         f"{out / 'table.parquet'}"]  # fmt: skip
    assert "Traceback" not in "\n".join(again.err)
    assert {n: (out / "runs" / n).read_bytes() for n in before} == before  # none rewritten
    _check_table(out)


def test_a_scheduler_back_within_the_grace_period_lets_the_sweep_go_on(sweep_file, tmp_path, procs):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    out = tmp_path / "out"
    sched, _ = _cluster(procs, port)
    run = Proc(*_sweep_cmd(sweep_file, out, "--scheduler", address, "--reconnect", str(WAIT)))
    procs.append(run)
    run.wait_for(rf"^sweep: \d+ % \(2/{N} runs")
    sched.p.send_signal(signal.SIGKILL)
    sched.p.wait(WAIT)
    run.wait_for(r"^lost the Dask scheduler ")
    k = len(_records(out))
    _cluster(procs, port)  # back at the same address, with a new worker
    assert run.wait() == 0, run.text()
    assert run.out == [f"{N} runs (0 done before, {N} now, 1 failed) -> {out / 'table.parquet'}"]
    assert f"the scheduler {address} answers again; {N - k} runs to go" in run.err
    assert "Traceback" not in "\n".join(run.err)
    _check_table(out)


def test_ctrl_c_stops_a_sweep_on_its_local_cluster_quietly(sweep_file, tmp_path, procs):
    out = tmp_path / "out"
    # its own session: the signal goes to the whole group, workers included, as Ctrl-C does
    run = Proc(*_sweep_cmd(sweep_file, out, "--workers", "2"), new_session=True)
    procs.append(run)
    run.wait_for(rf"^sweep: \d+ % \(2/{N} runs")
    os.killpg(run.p.pid, signal.SIGINT)
    assert run.wait() == 130, run.text()
    err = "\n".join(run.err)
    assert run.err[-1] == "interrupted"
    assert "Traceback" not in err and "CancelledError" not in err and "WARNING" not in err, err
    done = _records(out)  # every file whole (each parses), none half-written
    assert 2 <= len(done) < N
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    assert not (out / "table.parquet").exists()
