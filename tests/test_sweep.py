"""dfswarm sweep: sweep files checked before any run, runs on Dask, faults, resuming."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pytest
from click.testing import CliRunner

from dfswarm.apps.cli import main
from dfswarm.apps.sweep_spec import RandomPoints, SweepError, apply, load_sweep, parse_key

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


# the scheduler's HTTP routes on a free port, not 8787 (another Dask on this machine may hold it)
FREE_HTTP_PORT = {"dashboard_address": "127.0.0.1:0"}


@pytest.fixture
def base(tmp_path):
    (tmp_path / "base.toml").write_text(MISSION)
    return tmp_path


def _sweep(folder, body: str, name: str = "sweep.toml"):
    p = folder / name
    p.write_text('base = "base.toml"\n' + body)
    return p


def test_dotted_keys():
    assert parse_key("agents[0].positions") == ["agents", 0, "positions"]
    doc = {"agents": [{"positions": [[0, 0]]}], "controller": {}}
    apply(doc, "controller.beta", 4.0)
    apply(doc, "simulation.duration", 2.0)  # an optional table may be created
    apply(doc, "agents[0].positions", [[1.0, 1.0]])
    assert doc["controller"]["beta"] == 4.0 and doc["simulation"] == {"duration": 2.0}
    with pytest.raises(KeyError, match="no item"):
        apply(doc, "agents[3].positions", [[1.0, 1.0]])
    with pytest.raises(KeyError, match="unknown key"):
        apply(doc, "footprints.s.sigma", 1.0)


def test_grid_and_list_expansion(base):
    sw = load_sweep(_sweep(base, """
[parameters]
controller.beta = [1.0, 4.0, 10.0]
"agents[0].positions" = {random = [3, 5]}
seed = {range = 4}
"""))  # fmt: skip
    assert len(sw.runs) == 3 * 2 * 4
    assert {r["agents[0].positions"] for r in sw.runs} == {RandomPoints(3), RandomPoints(5)}
    assert len({sw.run_id(r) for r in sw.runs}) == len(sw.runs)
    lst = load_sweep(_sweep(base, """
mode = "list"
[parameters]
controller.beta = [1.0, 4.0]
controller.alpha = [2.0, 3.0]
seed = 7
""", "list.toml"))  # fmt: skip
    assert [(r["controller.beta"], r["controller.alpha"], r["seed"]) for r in lst.runs] == [
        (1.0, 2.0, 7), (4.0, 3.0, 7)]  # fmt: skip


@pytest.mark.parametrize(
    "body,key,problem",
    [
        ("controller.betaa = [1.0]", "controller.betaa", "unknown key"),
        ("controller.beta = []", "parameters.controller.beta", "must not be empty"),
        ('controller.beta = [1.0, "fast"]', "controller.beta", "expected a number (got 'fast')"),
        ("controller.beta = [1.0, -2.0]", "controller.beta", "must be > 0 (got -2.0)"),
        ('"agents[2].positions" = {random = 4}', "parameters.agents[2].positions", "no item [2]"),
        ("seed = {range = 0}", "parameters.seed", "range must be an integer >= 1"),
    ],
)
def test_bad_sweep_files_fail_before_running(base, body, key, problem):
    f = _sweep(base, f"[parameters]\n{body}\n")
    with pytest.raises(SweepError) as err:
        load_sweep(f)
    assert err.value.file == str(f) and err.value.key == key
    assert problem in str(err.value)
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "out")])
    assert r.exit_code == 2
    (line,) = r.output.strip().splitlines()
    assert line.startswith(f"error: {f}: {key}: ")
    assert not (base / "out").exists()  # nothing ran, nothing written


def _runs(out):
    return [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, scheduler_kwargs=FREE_HTTP_PORT
                                  ) as c:  # fmt: skip
        yield c


@pytest.mark.slow
def test_a_failed_run_is_recorded_and_the_sweep_goes_on(base, cluster):
    from dfswarm.apps.sweep import sweep

    pa = pytest.importorskip("pyarrow.parquet")
    f = _sweep(base, """
[parameters]
"controller.alpha" = [1.0, 1e9]
controller.law = ["switching", "gradient"]
""")  # fmt: skip
    res = sweep(f, base / "out", scheduler=cluster.scheduler_address)
    assert res["runs"] == 4 and res["failed"] == 2
    runs = _runs(base / "out")
    bad = [r for r in runs if r["status"] == "failed"]
    # alpha = 1e9 (the largest allowed) passes validation but throws the agents out of any
    # domain when run
    assert {r["params"]["controller.alpha"] for r in bad} == {1e9}
    assert all("SimulationError" in r["error"] for r in bad)
    assert all("\n" not in r["error"] for r in bad)
    table = pa.read_table(base / "out" / "table.parquet").to_pydict()
    assert sorted(table["status"]) == ["failed", "failed", "ok", "ok"]
    assert (base / "out" / "table.csv").read_text().count("\n") == 5
    assert (base / "out" / "sweep.png").exists()
    # a failed run is a result: the same sweep again runs nothing, and leaves its file alone
    files = {p: p.read_bytes() for p in (base / "out" / "runs").glob("*.json")}
    again = sweep(f, base / "out", scheduler=cluster.scheduler_address)
    assert (again["ran"], again["skipped"], again["failed"]) == (0, 4, 2)
    assert {p: p.read_bytes() for p in files} == files


@pytest.mark.slow
def test_a_killed_worker_loses_no_run(base, cluster):
    from dask.distributed import Client

    from dfswarm.apps.sweep import sweep

    f = _sweep(base, """
duration = 3.0
[parameters]
controller.law = ["lloyd", "assignment"]
seed = {range = 6}
"agents[0].positions" = {random = 3}
""")  # fmt: skip
    out = base / "out"
    killed = []

    # called by the sweep itself after its 2nd result: 10 runs are still to come, so the
    # worker dies mid-sweep by construction, with a run of this sweep assigned to it
    def kill_a_busy_worker(done, total):
        if done != 2 or killed:
            return
        busy = {w: keys for w, keys in c.processing().items()
                if any(str(k).startswith("dfswarm-run-") for k in keys)}  # fmt: skip
        assert busy, "no worker is running a run of the sweep"
        worker, keys = next(iter(busy.items()))
        pid = c.run(os.getpid, workers=[worker])[worker]
        os.kill(pid, signal.SIGKILL)
        killed.append((done, total, [str(k) for k in keys]))

    with Client(cluster, set_as_default=False) as c:
        res = sweep(f, out, scheduler=cluster.scheduler_address, progress=kill_a_busy_worker)
    ((done, total, lost),) = killed
    assert (done, total) == (2, 12)
    assert res["runs"] == 12 and res["failed"] == 0 and res["ran"] == 12
    runs = _runs(out)
    assert len(runs) == 12 and all(r["status"] == "ok" for r in runs)
    # the run the dead worker held was run again elsewhere and recorded once
    assert {f"dfswarm-run-{r['id']}" for r in runs} >= set(lost)


@pytest.mark.slow
def test_a_run_whose_workers_all_died_is_not_a_result(base):
    """With Dask's retries set to none, a worker killed while it holds a run makes that run
    fail with KilledWorker: no file for it, the others finish, ClusterLost; run again, it is
    run and recorded."""
    import dask
    from dask.distributed import Client, LocalCluster

    from dfswarm.apps.sweep import ClusterLost, sweep

    f = _sweep(base, "duration = 3.0\n[parameters]\nseed = {range = 4}\n"
                     '"agents[0].positions" = {random = 3}\n')  # fmt: skip
    out = base / "out"
    killed = []

    def kill_the_worker(done, total):
        if done != 1 or killed:
            return
        ((worker, keys),) = [(w, k) for w, k in c.processing().items() if k]
        os.kill(c.run(os.getpid, workers=[worker])[worker], signal.SIGKILL)
        killed.extend(str(k).removeprefix("dfswarm-run-") for k in keys)

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                          dashboard_address=None, scheduler_kwargs=FREE_HTTP_PORT
                          ) as cluster:  # fmt: skip
            with Client(cluster, set_as_default=False) as c:
                with pytest.raises(ClusterLost) as err:
                    sweep(f, out, scheduler=cluster.scheduler_address, progress=kill_the_worker)
            assert killed and err.value.left == len(killed)
            assert f"{len(killed)} run" in str(err.value) and "KilledWorker" in str(err.value)
            assert err.value.done == 4 - len(killed)
            assert not {p.stem for p in (out / "runs").glob("*.json")} & set(killed)
            res = sweep(f, out, scheduler=cluster.scheduler_address)
    assert (res["ran"], res["skipped"], res["failed"]) == (len(killed), 4 - len(killed), 0)
    assert {p.stem for p in (out / "runs").glob("*.json")} >= set(killed)


@pytest.mark.slow
def test_an_interrupted_sweep_leaves_whole_files_and_resumes(base, cluster):
    from dfswarm.apps.sweep import sweep

    f = _sweep(base, """
[parameters]
controller.law = ["lloyd", "assignment", "ergodic"]
seed = {range = 3}
"agents[0].positions" = {random = 3}
""")  # fmt: skip
    out = base / "out"

    def stop(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(f, out, scheduler=cluster.scheduler_address, progress=stop)
    names = [p.name for p in out.rglob("*")]
    assert not [n for n in names if n.endswith(".tmp")]
    assert len(_runs(out)) == 2 and not (out / "table.parquet").exists()
    # again, from the command line, on the cluster named by the environment
    env = {"DFSWARM_SCHEDULER": cluster.scheduler_address}
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(out), "-q"], env=env)
    assert r.exit_code == 0, r.output
    assert r.output.startswith("9 runs (2 done before, 7 now, 0 failed)")
    assert len(_runs(out)) == 9 and (out / "table.csv").read_text().count("\n") == 10


@pytest.mark.slow
def test_without_the_extra_the_error_names_it(base, monkeypatch):
    import sys

    from dfswarm.apps.sweep import sweep

    f = _sweep(base, "[parameters]\ncontroller.beta = [1.0]\n")
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(ImportError, match=r"dfswarm\[sweep\]"):
        sweep(f, base / "out")
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "out")])
    assert r.exit_code == 2 and "pip install 'dfswarm[sweep]'" in r.output


# ---------------------------------------------------------------- inputs bounded before any work
def test_runs_are_counted_before_any_is_made(base):
    import tracemalloc

    from dfswarm.apps.sweep_spec import MAX_RUNS

    tracemalloc.start()
    try:
        for body, key, n in [
            ("seed = {range = 1000000000}", "parameters.seed", "1,000,000,000"),
            # more runs than a C integer counts (len() of this range would overflow)
            (
                "controller.beta = {range = [1, 9223372036854775807]}\nseed = {range = 3}",
                "parameters.controller.beta",
                "27,670,116,110,564,327,418",
            ),
            ("controller.beta = [1.0, 2.0]\nseed = {range = 6000}", "parameters.seed", "12,000"),
        ]:
            f = _sweep(base, f"[parameters]\n{body}\n")
            with pytest.raises(SweepError) as err:
                load_sweep(f)
            assert err.value.key == key
            assert f"the sweep has {n} runs" in str(err.value)
            assert f"limit of {MAX_RUNS:,}" in str(err.value)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # counted, not expanded: a list of 10^9 seeds alone is 8 GB
    # the CLI: one line, exit 2; --max-runs raises the limit
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "out")])
    assert r.exit_code == 2 and "--max-runs" in r.output
    assert len(r.output.strip().splitlines()) == 1 and not (base / "out").exists()
    small = _sweep(base, "[parameters]\ncontroller.beta = [1.0, 2.0]\nseed = {range = 3}\n")
    with pytest.raises(SweepError, match="the sweep has 6 runs"):
        load_sweep(small, max_runs=5)
    assert len(load_sweep(small, max_runs=6).runs) == 6
    r = CliRunner().invoke(main, ["sweep", str(small), "--out", str(base / "o"), "--max-runs", "5"])
    assert r.exit_code == 2 and "the sweep has 6 runs" in r.output


def _invoke_bounded(args, fifo=None, timeout=60):
    """The CLI in a thread; if it is still blocked after ``timeout`` s, a writer is opened on
    ``fifo`` to release it and the test fails (rather than hang)."""
    box = []
    t = threading.Thread(target=lambda: box.append(CliRunner().invoke(main, args)), daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive() and fifo is not None:
        with open(fifo, "w"):
            pass
        t.join(10)
        pytest.fail(f"{args} blocked on the FIFO {fifo}")
    return box[0]


def test_sweep_files_and_bases_must_be_regular_files(base):
    fifo = base / "fifo.toml"
    os.mkfifo(fifo)
    as_base = _sweep(base, "[parameters]\nseed = [1]\n").read_text()
    (base / "b.toml").write_text(as_base.replace('"base.toml"', '"fifo.toml"'))
    (base / "d.toml").write_text(as_base.replace('"base.toml"', '"/dev/zero"'))
    for args, line in [
        (["/dev/zero"], "error: /dev/zero: not a file"),
        ([str(fifo)], f"error: {fifo}: not a file"),
        ([str(base / "b.toml")], f"error: {base / 'b.toml'}: base: {fifo}: not a file"),
        ([str(base / "d.toml")], f"error: {base / 'd.toml'}: base: /dev/zero: not a file"),
    ]:
        r = _invoke_bounded(["sweep", *args, "--out", str(base / "o")], fifo)
        assert r.exit_code == 2 and r.output.strip() == line
    assert not (base / "o").exists()


def _refusing_port():
    """A port on 127.0.0.1 that refuses connections for as long as the socket is held (bound,
    not listening), so that no other process can start listening there meanwhile."""
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    return s, s.getsockname()[1]


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_exit_4(base):
    f = _sweep(base, "[parameters]\nseed = {range = 3}\n")
    held, port = _refusing_port()
    with held:
        t0 = time.monotonic()
        r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "o"),
                                      "--scheduler", f"tcp://127.0.0.1:{port}"])  # fmt: skip
        took = time.monotonic() - t0
    assert r.exit_code == 4, r.output
    (line,) = r.output.strip().splitlines()
    assert line == (f"error: no Dask scheduler answers at tcp://127.0.0.1:{port} "
                    "(tried for 5 s): 0 of 3 runs done, 3 left")  # fmt: skip
    assert 5 <= took < 30 and not (base / "o").exists()  # nothing written
    for address, problem in [("nonsense", "missing port number"),
                             ("tcp://127.0.0.1:99999", "port 99999 is not between 1 and 65535"),
                             ("foo://x:1", "unsupported address scheme 'foo'")]:  # fmt: skip
        r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "o"),
                                      "--scheduler", address])  # fmt: skip
        assert r.exit_code == 2 and r.output.startswith(f"error: --scheduler {address!r}: ")
        assert problem in r.output


@pytest.mark.slow
def test_dry_run_counts_times_one_run_and_submits_nothing(base, cluster):
    from dfswarm.apps.sweep import estimate, sweep

    f = _sweep(base, "duration = 2.0\n[parameters]\nseed = {range = 5}\n"
                     '"agents[0].positions" = {random = 3}\n')  # fmt: skip
    out = base / "out"
    est = estimate(f, out, workers=2)
    assert (est["runs"], est["done"], est["todo"], est["workers"]) == (5, 0, 5, 2)
    assert est["status"] == "ok" and est["run_s"] > 0
    assert est["total_s"] == pytest.approx(3 * est["run_s"])  # 5 runs on 2 workers: 3 rounds
    assert not out.exists()
    # on a scheduler: its worker threads are counted, and nothing is submitted there
    sweep(f, out, scheduler=cluster.scheduler_address)  # 5 runs done
    (out / "runs" / next(iter(os.listdir(out / "runs")))).unlink()  # one to do again
    est = estimate(f, out, scheduler=cluster.scheduler_address)
    assert (est["runs"], est["done"], est["todo"], est["workers"]) == (5, 4, 1, 2)
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(out), "--dry-run",
                                  "--scheduler", cluster.scheduler_address])  # fmt: skip
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0] == "5 runs (4 done before, 1 to run)"
    assert lines[1].startswith("one run: ") and lines[1].endswith(" s, timed here")
    assert (
        lines[2].startswith("estimate: ") and " on 2 workers (the scheduler at tcp://" in lines[2]
    )
    assert lines[3] == "nothing submitted, nothing written (--dry-run)"
    assert len(os.listdir(out / "runs")) == 4  # the dry run ran nothing into the sweep


def test_the_cli_prints_progress_lines_without_a_terminal(base, cluster):
    f = _sweep(base, "[parameters]\nseed = {range = 4}\n")
    env = {"DFSWARM_SCHEDULER": cluster.scheduler_address}
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "o")], env=env)
    assert r.exit_code == 0, r.output
    progress = [ln for ln in r.output.splitlines() if ln.startswith("sweep: ")]
    # plain lines (dfswarm.apps.common.Progress: none in the first 2 s, then per 10 % or
    # 10 s; tested with a fake clock in test_inputs.py), the last one at the end
    assert progress and progress[-1].startswith("sweep: 100 % (4/4 runs, "), r.output
    assert "\r" not in r.output  # lines, not a bar
