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
                                  dashboard_address=None) as c:  # fmt: skip
        yield c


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
    with Client(cluster) as c:
        pids = list(c.run(os.getpid).values())
    killed = []

    def kill_one():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list((out / "runs").glob("*.json")):
            time.sleep(0.02)
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])

    t = threading.Thread(target=kill_one, daemon=True)
    t.start()
    res = sweep(f, out, scheduler=cluster.scheduler_address)
    t.join(5)
    assert killed
    assert res["runs"] == 12 and res["failed"] == 0
    runs = _runs(out)
    assert len(runs) == 12 and all(r["status"] == "ok" for r in runs)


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


def test_without_the_extra_the_error_names_it(base, monkeypatch):
    import sys

    from dfswarm.apps.sweep import sweep

    f = _sweep(base, "[parameters]\ncontroller.beta = [1.0]\n")
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(ImportError, match=r"dfswarm\[sweep\]"):
        sweep(f, base / "out")
    r = CliRunner().invoke(main, ["sweep", str(f), "--out", str(base / "out")])
    assert r.exit_code == 2 and "pip install 'dfswarm[sweep]'" in r.output
