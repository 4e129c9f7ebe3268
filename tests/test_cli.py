"""The ``dfswarm`` command line: run / validate / list, the wiring of reproduce and bench, and
clean failures (one line, exit status 2, nothing written)."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import pytest
from click.testing import CliRunner

from _cli_output import messages
from dfswarm.apps.cli import main

MISSION = """\
name = "tiny"
description = "A tiny test mission.\\nSecond line."

[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.25

[footprints.sensor]
shape = "gaussian"
sigma = {sigma}

[footprints.big]
shape = "gaussian"
amplitude = 2.0
sigma = 1.0

[[agents]]
footprint = "sensor"
positions = [[-2.5, -2.5], [2.5, -2.5], [0.0, 2.5]]

[[targets]]
footprint = "big"
positions = [[0.5, 0.5]]

[simulation]
dt = 0.1
duration = 1.0

[[events]]
time = 0.5
lose = [1]
"""


@pytest.fixture
def mission(tmp_path) -> Path:
    path = tmp_path / "mission.toml"
    path.write_text(MISSION.format(sigma="0.8"))
    return path


@pytest.fixture
def bad_mission(tmp_path) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(MISSION.format(sigma="-1.0"))
    return path


def _invoke(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args])


def _one_error_line(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    lines = messages(res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ")
    for n in needles:
        assert n in lines[0]
    assert "Traceback" not in res.output and res.stdout == ""


# ------------------------------------------------------------------ validate / list
def test_validate_ok(mission):
    res = _invoke("validate", mission)
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == f"{mission}: ok (3 agents, 1 task, grid 24 x 24)"


def test_validate_bad_value_is_one_line(bad_mission):
    res = _invoke("validate", bad_mission)
    _one_error_line(res, "bad.toml", "footprints.sensor.sigma", "> 0")


def test_validate_invalid_toml_and_missing_file(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("[domain\nbounds = 1\n")
    _one_error_line(_invoke("validate", broken), "broken.toml")
    _one_error_line(_invoke("validate", tmp_path / "nope.toml"), "nope.toml")


def test_list_shows_bundled_scenarios():
    from dfswarm.mission.load import bundled_scenarios, load_scenario

    res = _invoke("list")
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    names = bundled_scenarios()
    assert [ln.split()[0] for ln in lines] == names
    for name, line in zip(names, lines, strict=True):
        notes = load_scenario(name).notes.strip()
        if notes:
            assert line.endswith(notes.splitlines()[0])


# ------------------------------------------------------------------ run
@pytest.mark.slow
def test_run_writes_result_and_reports(mission, tmp_path):
    out = tmp_path / "runs" / "m1"
    res = _invoke("run", mission, "--out", out)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "summary.json", "trajectory.nc"]
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "tiny" and s["steps"] == 10 and s["law"] == "switching"
    assert s["agent_status"] == ["active", "lost", "active"]
    assert s["final_cost"] < s["initial_cost"]
    line = res.stdout.strip()
    assert "\n" not in line
    assert f"final cost {s['final_cost']:.6g}" in line and "10 steps" in line
    assert str(out) in line
    # not a terminal: no bar, only plain lines (a phase that took over 2 s on a busy machine)
    assert "\r" not in res.stderr and "\x1b" not in res.stderr
    for ln in res.stderr.splitlines():
        assert ln.startswith(("tiny: ", "writing ")) and ln.endswith((" ...", " s)")), ln


def test_run_overrides(mission, tmp_path):
    out = tmp_path / "o"
    res = _invoke(
        "run",
        mission,
        "--out",
        out,
        "--law",
        "gradient",
        "--duration",
        "0.3",
        "--no-figure",
        "--quiet",
        "--backend",
        "reference",
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.nc"]
    s = json.loads((out / "summary.json").read_text())
    assert s["law"] == "gradient" and s["steps"] == 3
    assert s["duration"] == pytest.approx(0.3) and s["time"] == pytest.approx(0.3)
    assert set(s["modes_final"]) == {"gradient"}


def test_run_bad_file_writes_nothing(bad_mission, tmp_path):
    out = tmp_path / "out"
    _one_error_line(_invoke("run", bad_mission, "--out", out), "footprints.sensor.sigma")
    assert not out.exists()


def test_run_unknown_scenario_name(tmp_path):
    out = tmp_path / "out"
    _one_error_line(_invoke("run", "no-such-scenario", "--out", out), "no-such-scenario")
    assert not out.exists()


def test_run_out_is_a_file(mission, tmp_path):
    out = tmp_path / "taken"
    out.write_text("x")
    _one_error_line(_invoke("run", mission, "--out", out), "not a directory")
    assert out.read_text() == "x"


def test_run_interrupted_exits_130_and_writes_nothing(mission, tmp_path, monkeypatch):
    import importlib

    sim = importlib.import_module(
        "dfswarm.sim.simulate"
    )  # the module (dfswarm.simulate is the function)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "simulate", interrupted)
    out = tmp_path / "out"
    res = _invoke("run", mission, "--out", out)
    assert res.exit_code == 130
    assert "interrupted" in res.stderr and "Traceback" not in res.output
    assert not out.exists()


def test_run_interrupted_while_saving(mission, tmp_path, monkeypatch):
    from dfswarm.output import plot

    def interrupted(fig, path, dpi=100):
        raise KeyboardInterrupt

    monkeypatch.setattr(plot, "render_png", interrupted)
    out = tmp_path / "out"
    res = _invoke("run", mission, "--out", out)
    assert res.exit_code == 130
    assert not out.exists()


def test_bad_option_is_a_usage_error(tmp_path):
    res = _invoke("run", "x.toml", "--out", tmp_path / "o", "--law", "magic")
    assert res.exit_code == 2 and "magic" in res.stderr
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ reproduce / bench wiring
def test_reproduce_is_wired(tmp_path, monkeypatch):
    calls = []

    def fake(names, out, *, quiet=False, progress=None):
        calls.append((names, Path(out), quiet))
        assert quiet or callable(progress)  # a bar per run, unless --quiet
        (Path(out) / "REPRODUCTION.md").write_text(f"{names}")
        return Path(out) / "REPRODUCTION.md"

    monkeypatch.setitem(
        sys.modules, "dfswarm.paper.reproduce", types.SimpleNamespace(reproduce=fake)
    )
    out = tmp_path / "r"
    res = _invoke("reproduce", "all", "--out", out)
    assert res.exit_code == 0, res.output
    assert str(out / "REPRODUCTION.md") in res.stdout
    # a second reproduction into the same directory needs --overwrite
    _one_error_line(_invoke("reproduce", "fig2a", "--out", out), "--overwrite")
    assert (out / "REPRODUCTION.md").read_text() == "['all']"
    res = _invoke("reproduce", "fig2a", "fig4b", "--out", out, "--quiet", "--overwrite")
    assert res.exit_code == 0, res.output
    assert (out / "REPRODUCTION.md").read_text() == "['fig2a', 'fig4b']"
    # written into a staging directory beside the target, moved into place when complete
    assert [(c[0], c[1].parent, c[1].name.startswith(".r."), c[2]) for c in calls] == [
        (["all"], tmp_path, True, False),
        (["fig2a", "fig4b"], tmp_path, True, True),
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    monkeypatch.undo()
    from dfswarm.paper.reproduce import FIGURES, figure_names

    assert figure_names(["all"]) == figure_names(None) == list(FIGURES)


def test_reproduce_unknown_name_is_bad_input(tmp_path, monkeypatch):
    def fake(names, out, *, quiet=False, progress=None):
        raise ValueError(f"unknown figure {names[0]!r}")

    monkeypatch.setitem(
        sys.modules, "dfswarm.paper.reproduce", types.SimpleNamespace(reproduce=fake)
    )
    _one_error_line(_invoke("reproduce", "fig99", "--out", tmp_path / "r"), "fig99")


def test_bench_is_wired(tmp_path, monkeypatch):
    calls = []

    def fake(*, json_out, plot, quick):
        calls.append((json_out, plot, quick))
        return 0

    monkeypatch.setitem(sys.modules, "dfswarm.apps.bench", types.SimpleNamespace(main=fake))
    assert _invoke("bench", "--quick").exit_code == 0
    assert _invoke("bench", "--json", "--plot", tmp_path / "b.png").exit_code == 0
    assert calls == [(False, None, True), (True, tmp_path / "b.png", False)]


# ------------------------------------------------------------------ the real console script
@pytest.mark.slow
def test_console_script_reports_bad_file_without_traceback(bad_mission, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "dfswarm", "run", str(bad_mission), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "sigma" in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()
