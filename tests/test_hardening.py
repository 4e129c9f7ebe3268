"""Hostile inputs and interrupted runs (issue 13): no traceback from any file, a run
directory complete or untouched, a failed run that says so, resources said before a run."""

from __future__ import annotations

import io as _io
import json
import os
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from _cli_output import messages
from dfswarm.apps import cli
from dfswarm.apps.cli import main
from dfswarm.output import io

MISSION = """\
name = "{name}"

[domain]
bounds = {bounds}
spacing = {spacing}

[footprints.sensor]
shape = "gaussian"
sigma = 0.8

[footprints.big]
shape = "gaussian"
amplitude = {amplitude}
sigma = 1.0

[controller]
alpha = {alpha}

[[agents]]
footprint = "sensor"
positions = [[-2.5, -2.5], [2.5, -2.5], [0.0, 2.5]]

[[targets]]
footprint = "big"
positions = [[0.5, 0.5]]

[task]
penalty_power = {power}

[simulation]
dt = {dt}
duration = {duration}
"""
DEFAULTS = {
    "name": "tiny",
    "bounds": "[[-3.0, 3.0], [-3.0, 3.0]]",
    "spacing": 0.25,
    "amplitude": 2.0,
    "alpha": 1.0,
    "power": 2.0,
    "dt": 0.1,
    "duration": 1.0,
}


def _mission(tmp_path: Path, file: str = "m.toml", **kw) -> Path:
    path = tmp_path / file
    path.write_text(MISSION.format(**{**DEFAULTS, **kw}))
    return path


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _one_error_line(res, code: int = 2, *needles: str) -> str:
    assert res.exit_code == code, res.output
    lines = messages(res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in res.output
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _consistent_run(d: Path) -> str | None:
    """The scenario name of the one complete run in ``d`` (None if ``d`` does not exist);
    fails if the directory is partial or mixes two runs."""
    if not d.exists():
        return None
    names = sorted(p.name for p in d.iterdir())
    assert names in (
        ["figure.png", "summary.json", "trajectory.nc"],
        ["summary.json", "trajectory.nc"],
    ), names
    s = json.loads((d / "summary.json").read_text())
    ds = io.load_trajectory(d)
    assert ds.attrs["scenario"] == s["scenario"]
    np.testing.assert_allclose(ds.cost.values[-1], s["final_cost"], rtol=1e-12)
    assert len(ds.time) == s["samples"]
    return s["scenario"]


# ------------------------------------------------------------------ no traceback from a file
@pytest.mark.parametrize(
    ("kw", "needles"),
    [
        ({"bounds": "[[-1e300, 1e300], [-1e300, 1e300]]", "spacing": 1e299}, ("domain.bounds",)),
        (
            {"bounds": "[[-1e308, 1e308], [-1e308, 1e308]]", "spacing": 1e307},
            ("domain.bounds[0][0]", "±1e12"),
        ),
        ({"dt": 100.0, "duration": 40.0}, ("simulation.dt", "duration")),
        ({"amplitude": 1e200}, ("footprints.big.amplitude", "must be <= 1e+06")),
        ({"amplitude": 1e6, "power": 60.0}, ("task.penalty_power", "infinite at t = 0")),
        ({"amplitude": 10.0, "power": 400.0}, ("task.penalty_power", "must be <= 64")),
    ],
)
def test_bad_numbers_are_one_line(tmp_path, kw, needles):
    _one_error_line(_invoke("validate", _mission(tmp_path, **kw)), 2, *needles)


@pytest.mark.parametrize(
    "text",
    [
        "x = " + "[" * 500 + "]" * 500 + "\n",  # RecursionError in tomllib
        "a" + ".a" * 500 + " = 1\n",  # 500 dotted keys
        "x = " + "{a = " * 400 + "1" + "}" * 400 + "\n",  # 400 nested inline tables
    ],
)
def test_deep_nesting_is_one_line(tmp_path, text):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    line = _one_error_line(_invoke("validate", path), 2, "nested more than")
    assert len(line) < 300


def _png_header(width: int, height: int) -> bytes:
    """A greyscale PNG whose header claims width x height (no pixel data needed to refuse)."""
    from PIL import Image

    buf = _io.BytesIO()
    Image.new("L", (1, 1)).save(buf, format="PNG")
    b = bytearray(buf.getvalue())
    b[16:24] = struct.pack(">II", width, height)
    b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
    return bytes(b)


RASTER = """\
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.25
[footprints.cam]
shape = "raster"
file = "{file}"
cell = 0.1
[footprints.dot]
shape = "gaussian"
sigma = 0.5
[[agents]]
footprint = "cam"
positions = [[0.0, 0.0]]
[[targets]]
footprint = "dot"
positions = [[0.5, 0.5]]
"""


@pytest.mark.parametrize("side", [20000, 12000])
def test_huge_raster_refused_from_its_header(tmp_path, side):
    (tmp_path / "huge.png").write_bytes(_png_header(side, side))
    path = tmp_path / "r.toml"
    path.write_text(RASTER.format(file="huge.png"))
    line = _one_error_line(_invoke("validate", path), 2, "footprints.cam.file", "too large")
    assert "16,777,216" in line  # the limit is in the message


def test_complex_npy_raster_refused(tmp_path):
    np.save(tmp_path / "c.npy", np.ones((4, 4), complex))
    path = tmp_path / "r.toml"
    path.write_text(RASTER.format(file="c.npy"))
    _one_error_line(_invoke("validate", path), 2, "real numbers", "complex")


def test_misspelt_key_before_missing_key(tmp_path):
    path = _mission(tmp_path)
    path.write_text(path.read_text().replace("positions = [[-2.5", "postions = [[-2.5"))
    _one_error_line(
        _invoke("validate", path),
        2,
        "agents[0].postions",
        "unknown key 'postions' (did you mean 'positions'?)",
    )


@pytest.mark.slow
def test_fuzzed_bundled_files_accept_or_one_line():
    """Mutated bundled scenarios load or raise the one-line ScenarioError, nothing else.
    (domain is left alone: a valid 10^8-cell grid is slow to build, not wrong.)"""
    import tomllib

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from dfswarm.mission.load import ScenarioError, bundled_path, scenario_from_dict

    names = ["example", "teams", "loss", "moving", "hetero"]
    docs = {n: tomllib.loads(bundled_path(n).read_text()) for n in names}
    leaf = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**30), 10**30),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
        st.lists(st.floats(-10, 10), max_size=4),
        st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    )

    def paths(doc, loc=()):
        if isinstance(doc, dict):
            for k, v in doc.items():
                if (*loc, k) != ("domain",):
                    yield (*loc, k)
                    yield from paths(v, (*loc, k))
        elif isinstance(doc, list):
            for i, v in enumerate(doc):
                yield (*loc, i)
                yield from paths(v, (*loc, i))

    @settings(
        max_examples=120, deadline=None, database=None, suppress_health_check=list(HealthCheck)
    )
    @given(st.sampled_from(names), st.data())
    def check(name, data):
        doc = json.loads(json.dumps(docs[name]))
        for _ in range(data.draw(st.integers(1, 3))):
            where = data.draw(st.sampled_from(list(paths(doc))))
            parent = doc
            for part in where[:-1]:
                parent = parent[part]
            action = data.draw(st.sampled_from(["set", "delete", "misspell"]))
            key = where[-1]
            if action == "delete":
                del parent[key]
            elif action == "misspell" and isinstance(key, str):
                parent[key[::-1] + "x"] = parent.pop(key)
            else:
                value = data.draw(leaf)
                if value is None:
                    continue
                parent[key] = value
        try:
            scenario_from_dict(doc, source="fuzz.toml")
        except ScenarioError as exc:
            text = str(exc)
            assert "\n" not in text and text.startswith("fuzz.toml")

    check()


# ------------------------------------------------------------------ run directories
@pytest.mark.slow
def test_existing_run_refused_then_overwrite_replaces_it(tmp_path):
    out = tmp_path / "run"
    assert _invoke("run", _mission(tmp_path, name="first"), "--out", out).exit_code == 0
    second = _mission(tmp_path, "b.toml", name="second")
    _one_error_line(_invoke("run", second, "--out", out), 2, "--overwrite")
    assert _consistent_run(out) == "first"
    res = _invoke("run", second, "--out", out, "--overwrite", "--no-figure")
    assert res.exit_code == 0, res.output
    assert _consistent_run(out) == "second"  # and no figure of the first run left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.toml", "m.toml", "run"]


def test_overwrite_refuses_a_directory_that_is_not_a_run(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    _one_error_line(_invoke("run", _mission(tmp_path), "--out", out, "--overwrite"), 2, "not a")
    assert (out / "thesis.tex").read_text() == "precious"


@pytest.mark.slow
@pytest.mark.parametrize("point", range(4))
def test_failure_at_every_write_keeps_the_old_run(tmp_path, monkeypatch, point):
    """Ctrl-C, or a full disk, at each file of the save: the old run stays complete."""
    import errno

    out = tmp_path / "run"
    assert _invoke("run", _mission(tmp_path, name="old"), "--out", out).exit_code == 0
    real, calls = io.write_atomic, []

    def failing(path, write):
        calls.append(path)
        if len(calls) > point:
            if point % 2:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            raise KeyboardInterrupt
        return real(path, write)

    monkeypatch.setattr(io, "write_atomic", failing)
    res = _invoke("run", _mission(tmp_path, "n.toml", name="new"), "--out", out, "--overwrite")
    if point == 3:  # all three files written: the new run is in place
        assert res.exit_code == 0 and _consistent_run(out) == "new"
        return
    assert res.exit_code == (1 if point % 2 else 130), res.output
    if point % 2:
        _one_error_line(res, 1, "No space left on device")
    assert "Traceback" not in res.output
    assert _consistent_run(out) == "old"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(
    "out", ["", "dangling", "file", "ro/sub"], ids=["empty", "dangling", "file", "unwritable"]
)
def test_out_checked_before_the_run(tmp_path, monkeypatch, out):
    from dfswarm.sim import simulate as sim

    monkeypatch.setattr(sim, "simulate", lambda *a, **k: pytest.fail("simulated"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    (tmp_path / "ro").mkdir(mode=0o500)
    if out == "ro/sub" and os.access(tmp_path / "ro", os.W_OK):
        pytest.skip("running as a user who can write anywhere")
    res = _invoke("run", _mission(tmp_path), "--out", out)
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file", "m.toml", "ro"]


@pytest.mark.slow
def test_current_directory_is_never_replaced(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert _invoke("run", _mission(tmp_path), "--out", out).exit_code == 0
    monkeypatch.chdir(out)
    _one_error_line(_invoke("run", tmp_path / "m.toml", "--out", ".", "--overwrite"), 2, "current")
    assert _consistent_run(out) == "tiny"


def test_stale_leftovers_of_a_killed_writer_are_cleaned(tmp_path):
    """SIGKILL between the two renames of an overwrite: the old run is put back."""
    old = tmp_path / ".run.12345.old"
    old.mkdir()
    (old / "summary.json").write_text("{}")
    (tmp_path / ".run.abcd1234.staging").mkdir()
    with io.run_directory(tmp_path / "run", overwrite=True) as stage:
        assert (tmp_path / "run" / "summary.json").exists()  # restored under the lock
        (stage / "summary.json").write_text('{"new": 1}')
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == {"new": 1}


HOLD = (
    "import sys, time; from dfswarm.output.io import run_directory\n"
    "with run_directory(sys.argv[1]) as d:\n"
    "    print('held', flush=True); time.sleep(30)\n"
)


@pytest.mark.slow
def test_lock_stops_a_second_writer(tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        line = _one_error_line(_invoke("run", _mission(tmp_path), "--out", out), 2)
        assert f"pid {holder.pid}" in line
    finally:
        holder.send_signal(signal.SIGINT)
        holder.wait(10)
    assert not out.exists()  # the interrupted holder wrote nothing


def _dfswarm(*args):
    return [sys.executable, "-m", "dfswarm.apps.cli", *map(str, args)]


@pytest.mark.slow
def test_two_runs_racing_leave_one_consistent_run(tmp_path):
    out = tmp_path / "run"
    a = _mission(tmp_path, "a.toml", name="alpha", duration=2.0)
    b = _mission(tmp_path, "b.toml", name="beta", duration=2.0)
    procs = [subprocess.Popen(_dfswarm("run", f, "--out", out, "-q"), stderr=subprocess.PIPE,
                              text=True) for f in (a, b)]  # fmt: skip
    codes = [p.wait(120) for p in procs]
    errs = [p.stderr.read() for p in procs]
    assert sorted(codes) == [0, 2], errs
    loser = errs[codes.index(2)]
    assert "Traceback" not in loser and ("--overwrite" in loser or "pid" in loser)
    assert _consistent_run(out) == ("alpha", "beta")[codes.index(0)]


def _staging(tmp_path: Path) -> list[Path]:
    return [q for q in tmp_path.iterdir() if q.name.endswith(".staging")]


def _reached(phase: str, tmp_path: Path) -> bool:
    """Whether a ``run --out tmp_path/run`` has reached ``phase``: ``simulating`` (its
    staging directory exists, still empty) or ``saving`` (a file is being written in it)."""
    try:
        files = [f for d in _staging(tmp_path) for f in d.iterdir()]
    except FileNotFoundError:  # the staging directory was just renamed into place
        return False
    return bool(_staging(tmp_path)) and (bool(files) if phase == "saving" else not files)


@pytest.mark.slow
@pytest.mark.parametrize(
    "phase, sig",
    [("starting", signal.SIGINT), ("simulating", signal.SIGTERM), ("saving", signal.SIGINT),
     ("saving", signal.SIGTERM)],
    ids=["starting-INT", "simulating-TERM", "saving-INT", "saving-TERM"],
)  # fmt: skip
def test_sigint_sigterm_at_each_phase_leave_old_or_new_run(tmp_path, phase, sig):
    out = tmp_path / "run"
    assert _invoke("run", _mission(tmp_path, name="old"), "--out", out).exit_code == 0
    new = _mission(tmp_path, "n.toml", name="new", duration=10.0, spacing=0.1)
    p = subprocess.Popen(_dfswarm("run", new, "--out", out, "--overwrite", "-q"),
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        end = time.monotonic() + 120
        while phase != "starting" and not _reached(phase, tmp_path):  # wait for the phase
            assert p.poll() is None, f"the run ended before {phase}: {p.stderr.read()}"
            assert time.monotonic() < end, f"the run never reached {phase}"
            time.sleep(0.002)
        p.send_signal(sig)
        code = p.wait(120)
    finally:
        p.kill()
    err = p.stderr.read()
    assert "Traceback" not in err, err
    name = _consistent_run(out)
    if phase == "starting":  # before dfswarm's handlers (-sig) or just after them (130)
        assert code in (130, -sig) and name == "old", (code, err)
    elif phase == "simulating":  # interrupted: the old run stays
        assert code == 130 and name == "old", (code, err)
    else:  # while writing: the old run, or the new one if the signal came during the final
        # renames (held until the new run is in place) or while Python was exiting
        assert code in (0, 130, -sig), (code, err)
        assert name == "new" if code == 0 else name in ("old", "new")
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]


# ------------------------------------------------------------------ failed runs and resources
def test_simulation_error_exits_3_and_keeps_nothing(tmp_path, monkeypatch):
    from dfswarm.sim import simulate as sim
    from dfswarm.sim.simulator import SimulationError

    def blows_up(*a, **k):
        raise SimulationError(7, 0.35, "a position", "(agent 1)")

    monkeypatch.setattr(sim, "simulate", blows_up)
    out = tmp_path / "run"
    line = _one_error_line(_invoke("run", _mission(tmp_path), "--out", out), 3)
    assert "step 7" in line and "a position" in line and "too large" in line
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


def test_budget_refuses_past_available_memory(tmp_path, monkeypatch):
    from dfswarm.mission.load import load_scenario
    from dfswarm.output import budget

    path = _mission(tmp_path, spacing=0.002)  # 3000 x 3000 cells
    b = budget.estimate(load_scenario(path))
    assert b.memory >= 3000**2 * budget.GRID_BYTES_PER_CELL
    assert b.output >= 2 * 3000**2 * 8  # the final D* and E
    monkeypatch.setattr(budget, "available_memory", lambda: b.memory // 2)
    line = _one_error_line(_invoke("run", path, "--out", tmp_path / "o"), 2, "--force")
    spacing = float(line.split("domain.spacing of ")[1].split()[0])
    assert spacing > 0.002
    fits = load_scenario(_mission(tmp_path, "f.toml", spacing=spacing))
    assert budget.estimate(fits).memory <= b.memory // 2
    assert not (tmp_path / "o").exists()
    sc = load_scenario(path)
    assert budget.check_budget(sc, force=True, available=1) == ""  # --force: runs, under 1 GiB
    huge = load_scenario(_mission(tmp_path, "h.toml", spacing=0.0006))  # 10^8 cells
    # the issue measured 6.8 GB in one step and a 1.6 GB trajectory for such a grid
    assert "9.8 GB of memory and 1.6 GB of output" in budget.check_budget(huge, available=10**15)


def test_first_run_says_it_compiles(tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "kernels_compiled", lambda: False)
    res = _invoke("run", _mission(tmp_path), "--out", tmp_path / "o", "--no-figure")
    assert res.exit_code == 0 and "compiling the numerical kernels" in res.stderr
    res = _invoke("run", _mission(tmp_path), "--out", tmp_path / "p", "-q", "--no-figure")
    assert res.exit_code == 0 and res.stderr == ""


def test_bench_plot_directory_refused_before_the_bench(tmp_path, monkeypatch):
    import dfswarm.apps.bench as bench

    monkeypatch.setattr(bench, "main", lambda **k: pytest.fail("the bench ran"))
    _one_error_line(_invoke("bench", "--quick", "--plot", tmp_path), 2, "is a directory")


# ------------------------------------------------------------------ new commands
def test_show_prints_a_bundled_scenario(tmp_path):
    from dfswarm.mission.load import bundled_path

    res = _invoke("show", "example")
    assert res.exit_code == 0
    assert res.stdout == bundled_path("example").read_text()
    (tmp_path / "x.toml").write_text(res.stdout)
    assert _invoke("validate", tmp_path / "x.toml").exit_code == 0
    _one_error_line(_invoke("show", "nope"), 2, "nope", "example")


@pytest.mark.slow
def test_animate_writes_a_gif(tmp_path):
    out = tmp_path / "o"
    res = _invoke("run", _mission(tmp_path), "--out", out, "--no-figure", "--animate", "gif")
    assert res.exit_code == 0, res.output
    from PIL import Image

    with Image.open(out / "animation.gif") as im:
        assert im.format == "GIF" and im.n_frames == 11  # one frame per recorded sample


# ------------------------------------------------------------------ the listed runtime cases
def test_example_with_amplitude_10_and_power_400_is_refused(tmp_path):
    from dfswarm.mission.load import bundled_path

    text = bundled_path("example").read_text().replace("amplitude = 1.0", "amplitude = 10.0")
    path = tmp_path / "ex.toml"
    path.write_text(text + "\n[task]\npenalty_power = 400.0\n")
    _one_error_line(_invoke("validate", path), 2, "task.penalty_power", "must be <= 64")
    path.write_text(text.replace("amplitude = 10.0", "amplitude = 1e6") + "[task]\n"
                    "penalty_power = 60.0\n")  # fmt: skip
    _one_error_line(_invoke("validate", path), 2, "infinite at t = 0", "1e+06^60")


def test_huge_gain_stops_the_run_with_exit_3(tmp_path):
    """The largest gain allowed still throws the agents across the domain: a failed run."""
    out = tmp_path / "o"
    path = _mission(tmp_path, alpha=1e9)
    line = _one_error_line(_invoke("run", path, "--out", out, "--law", "gradient"), 3)
    assert "step 0" in line and "step length is too large" in line and "gains" in line
    assert not out.exists()


@pytest.mark.parametrize("alpha", [1e300, 1e308])
def test_gain_past_its_bound_is_refused(tmp_path, alpha):
    """Once these threw the agents to the border (1e300) or left them still (1e308)."""
    path = _mission(tmp_path, alpha=alpha)
    _one_error_line(_invoke("validate", path), 2, "controller.alpha", "must be <= 1e+09")


def test_radius_and_neighbourhood_beyond_the_domain_refused(tmp_path):
    path = _mission(tmp_path)
    path.write_text(path.read_text().replace("sigma = 0.8", "sigma = 0.8\nradius = 1e9"))
    _one_error_line(_invoke("validate", path), 2, "footprints.sensor.radius", "diagonal 8.485")
    path = _mission(tmp_path)
    path.write_text(path.read_text().replace("alpha = 1.0", "alpha = 1.0\nneighborhood = 2e6"))
    _one_error_line(_invoke("validate", path), 2, "controller.neighborhood", "larger than")


# ------------------------------------------------------------------ figures
@pytest.fixture(scope="module")
def tiny_result(tmp_path_factory):
    from dfswarm.mission.load import load_scenario
    from dfswarm.sim.simulate import simulate

    return simulate(load_scenario(_mission(tmp_path_factory.mktemp("m"))))


@pytest.mark.slow
def test_huge_swarm_with_huge_reach_draws_few_artists(tiny_result):
    """100,000 agents and a target reach of 1e9: tracks thinned, ends in one artist, the
    reach circle (round the whole box) not drawn — so the figure draws in seconds."""
    import dataclasses

    from matplotlib.figure import Figure

    import dfswarm as dfs
    from dfswarm.output import plot

    r = tiny_result
    n = 100_000
    rng = np.random.default_rng(0)
    pos = rng.uniform(-3, 3, (len(r.time), n, 2))
    big = dfs.GaussianFootprint(2.0, 1.0, 1e9)
    task = dataclasses.replace(
        r.scenario.tasks[0], targets=[dataclasses.replace(r.scenario.tasks[0].targets[0],
                                                          footprint=big)])  # fmt: skip
    sc = dataclasses.replace(r.scenario, tasks=[task])
    huge = dataclasses.replace(
        r,
        scenario=sc,
        positions=pos,
        headings=np.zeros((len(r.time), n)),
        mode=np.ones((len(r.time), n), np.int8),
        status=np.ones((len(r.time), n), np.int8),
        membership=np.ones((len(r.time), n, 1), bool),
    )
    ax = Figure().add_subplot()
    art = plot.plot_trajectories(huge, ax)
    assert len(art["tracks"]) == plot.MAX_TRACKS
    assert art["reach"] == []  # a circle holding the whole box has no visible outline
    ends = sum(len(e.get_xdata()) for e in art["ends"])
    assert ends == n  # every agent's end is still drawn
    assert len(ax.lines) < plot.MAX_TRACKS + 10
    assert all(len(t.get_xdata()) <= plot.MAX_TRACK_POINTS + 2 for t in art["tracks"])


def test_legend_explains_circles_and_hides_no_target(tiny_result):
    from matplotlib.figure import Figure

    from dfswarm.output import plot

    fig = Figure(layout="constrained")
    ax = fig.add_subplot()
    art = plot.plot_trajectories(tiny_result, ax)
    labels = [t.get_text() for t in art["legend"].get_texts()]
    assert any("reach" in s for s in labels) and art["reach"]
    fig.canvas.draw()
    box = art["legend"].get_window_extent()
    for tg in art["targets"]:
        x, y = ax.transData.transform(np.column_stack(tg.get_data())[0])
        assert not box.contains(x, y)
    assert min(t.get_zorder() for t in art["targets"]) > max(e.get_zorder() for e in art["ends"])


@pytest.mark.slow
def test_multi_task_figure_has_one_panel_per_task(tmp_path):
    from dfswarm.mission.load import load_scenario
    from dfswarm.output import plot
    from dfswarm.sim.simulate import simulate

    res = simulate(load_scenario("teams"), duration=0.2)
    fig = plot.figure_for(res)
    titles = [a.get_title() for a in fig.axes]
    for name in res.task_names:
        assert sum(f"task {name}" in t for t in titles) == 1, titles


def test_interrupted_reproduce_leaves_nothing(tmp_path, monkeypatch):
    import types

    def fake(names, out, *, quiet=False, progress=None):
        (Path(out) / "fig2a").mkdir()
        (Path(out) / "fig2a" / "summary.json").write_text("{}")
        raise KeyboardInterrupt  # before REPRODUCTION.md

    monkeypatch.setitem(
        sys.modules, "dfswarm.paper.reproduce", types.SimpleNamespace(reproduce=fake)
    )
    res = _invoke("reproduce", "fig2a", "--out", tmp_path / "r")
    assert res.exit_code == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_bench_report_speaks_to_users():
    import inspect

    import dfswarm.apps.bench as bench

    text = inspect.getsource(bench.format_report)
    assert "issue" not in text.lower() and "MISSED" not in text


def test_duration_shorter_than_dt_refused(tmp_path):
    res = _invoke("run", _mission(tmp_path), "--out", tmp_path / "o", "--duration", "0.01")
    _one_error_line(res, 2, "--duration", "dt = 0.1")
    assert not (tmp_path / "o").exists()


def test_mp4_without_ffmpeg_refused_before_the_run(tmp_path, monkeypatch):
    from matplotlib import animation

    from dfswarm.sim import simulate as sim

    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    monkeypatch.setattr(sim, "simulate", lambda *a, **k: pytest.fail("simulated"))
    res = _invoke("run", _mission(tmp_path), "--out", tmp_path / "o", "--animate", "mp4")
    _one_error_line(res, 2, "ffmpeg")


def test_ctrl_c_inside_a_c_callback_stops_the_run_at_its_next_step(monkeypatch):
    """Numba's compiler calls back into Python from C; a Ctrl-C landing there is swallowed and
    would be printed as an 'ignored exception' traceback. The CLI's hook keeps it instead, and
    the run stops at its next step; anything else is reported as Python would."""
    import types

    from dfswarm.apps import common as cli

    printed = []
    monkeypatch.setattr(sys, "__unraisablehook__", lambda u: printed.append(u))
    monkeypatch.setattr(cli, "_interrupt_pending", [])
    steps = []
    progress = cli.interruptible(lambda k, n: steps.append(k))
    progress(1, 10)
    cli.interrupt_in_callback(types.SimpleNamespace(exc_type=KeyboardInterrupt))
    assert printed == [] and steps == [1]
    with pytest.raises(KeyboardInterrupt):
        progress(2, 10)
    assert steps == [1]
    other = types.SimpleNamespace(exc_type=ValueError)
    cli.interrupt_in_callback(other)
    assert printed == [other]
    # an llvmlite finalizer failing after an interrupted compile: nothing printed
    from llvmlite.binding import ffi

    debris = types.SimpleNamespace(exc_type=AttributeError, object=ffi.ObjectRef.__del__)
    cli.interrupt_in_callback(debris)
    assert printed == [other]
    elsewhere = types.SimpleNamespace(exc_type=AttributeError, object=types.SimpleNamespace)
    cli.interrupt_in_callback(elsewhere)
    assert printed == [other, elsewhere]
