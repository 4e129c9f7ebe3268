"""Hostile inputs, second round (issue 23): every numeric key bounded before any work, a cost
that vanishes at t = 0 refused, odd files named for what they are, names shown escaped,
warnings as one line, internal errors with their own exit status, and `show --out`."""

from __future__ import annotations

import copy
import io
import itertools
import json
import math
import os
import re
import tomllib
import typing
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from _cli_output import messages
from dfswarm.apps import common
from dfswarm.apps.cli import main
from dfswarm.mission import spec
from dfswarm.mission.load import ScenarioError, bundled_scenarios, scenario_from_dict
from dfswarm.sim.simulate import simulate
from dfswarm.sim.simulator import SimulationError

BASE = """\
name = "tiny"
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.25

[footprints.sensor]
shape = "gaussian"
sigma = 0.8
radius = 1.6

[[agents]]
footprint = "sensor"
positions = [[-2.0, -2.0], [2.0, -2.0]]

[[targets]]
footprint = "sensor"
positions = [[0.5, 0.5]]

[controller]
law = "switching"

[simulation]
dt = 0.1
duration = 1.0
"""


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _one_error(res, code: int, *needles: str) -> str:
    assert res.exit_code == code, res.output
    lines = messages(res.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.output
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ every key bounded
def _limits(tp) -> list[spec.Limit]:
    found = [m for m in getattr(tp, "__metadata__", ()) if isinstance(m, spec.Limit)]
    for arg in typing.get_args(tp):
        found += _limits(arg)
    return found


def _bounded_fields() -> dict[tuple[str, str], spec.Limit]:
    """Every bounded key: the schema's own, and the plug-in tables' (each registered shape's,
    law's and vehicle model's declared parameters, :mod:`dfswarm.core.params`)."""
    from dfswarm.core.footprints import FOOTPRINTS
    from dfswarm.core.params import params_of
    from dfswarm.sim.dynamics import VEHICLES
    from dfswarm.sim.laws import gain_params

    out = {}
    for obj in vars(spec).values():
        if isinstance(obj, type) and issubclass(obj, spec._Table) and obj is not spec._Table:
            for name, info in obj.model_fields.items():
                found = _limits(info.annotation) + [
                    m for m in info.metadata if isinstance(m, spec.Limit)
                ]
                if found:
                    out[(obj.__name__, name)] = found[0]
    plugins = {
        "FootprintSpec": [p for _, shape in FOOTPRINTS.items() for p in shape.params],
        "ControllerSpec": list(gain_params().values()),
        "VehicleSpec": [p for _, cls in VEHICLES.items() for p in params_of(cls)],
    }
    for table, params in plugins.items():
        for p in params:
            if p.bounds.why and p.bounds.le is not None:
                out.setdefault((table, p.name), spec.Limit(le=p.bounds.le, why=p.bounds.why))
    return out


def test_every_numeric_key_has_a_bound_in_the_json_schema():
    """Each number or integer in the schema has a maximum (the generated key reference lists
    it), and a Limit's reason travels with it."""
    from dfswarm.mission.schema import mission_json_schema

    schema = mission_json_schema()  # the plug-in tables' keys too (from the registries)
    unbounded, reasons = [], 0

    def walk(node, where):
        nonlocal reasons
        if isinstance(node, dict):
            bounded = "maximum" in node or "exclusiveMaximum" in node  # fov_deg < 180
            if node.get("type") in ("number", "integer") and not bounded:
                unbounded.append(where)
            reasons += "x-limit" in node
            for k, v in node.items():
                walk(v, f"{where}.{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{where}[{i}]")

    walk(schema, "")
    assert unbounded == []
    assert reasons >= 60


# Where each bounded key lives, as (dotted path in the TOML dict, extra tables it needs). A
# path ending in [0] sets one item of a list; "x2" doubles the value into a point or row.
PLACES: dict[tuple[str, str], tuple[str, dict]] = {
    ("DomainSpec", "bounds"): ("domain.bounds[0][0]", {}),
    ("DomainSpec", "spacing"): ("domain.spacing", {}),
    ("ExportSpec", "altitude"): ("agents[0].export.altitude", {}),
    ("ExportSpec", "speed"): ("agents[0].export.speed", {}),
    ("ExportSpec", "tolerance"): ("agents[0].export.tolerance", {}),
    ("FootprintSpec", "amplitude"): ("footprints.sensor.amplitude", {}),
    ("FootprintSpec", "sigma"): ("footprints.sensor.sigma", {}),
    ("FootprintSpec", "radius"): ("footprints.sensor.radius", {}),
    ("FootprintSpec", "edge"): ("footprints.disk.edge", {}),
    ("FootprintSpec", "cell"): ("footprints.cam.cell", {}),
    ("FootprintSpec", "scale"): ("footprints.cam.scale", {}),
    **{
        ("ControllerSpec", k): (f"controller.{k}", {})
        for k in (
            "alpha",
            "alpha_heading",
            "beta",
            "gamma_pf",
            "gamma_d",
            "turn_gain",
            "gamma",
            "neighborhood",
            "cruise_speed",
        )
    },
    ("ControllerSpec", "lloyd_gain"): ("controller.lloyd_gain", {"law": "lloyd"}),
    ("ControllerSpec", "assign_gain"): ("controller.assign_gain", {"law": "assignment"}),
    ("ControllerSpec", "assign_speed"): ("controller.assign_speed", {"law": "assignment"}),
    ("ControllerSpec", "ergodic_speed"): ("controller.ergodic_speed", {"law": "ergodic"}),
    ("VehicleSpec", "max_speed"): ("agents[0].vehicle.max_speed", {"vehicle": "unicycle"}),
    ("VehicleSpec", "min_speed"): ("agents[0].vehicle.min_speed", {"vehicle": "unicycle"}),
    ("VehicleSpec", "max_turn_rate"): ("agents[0].vehicle.max_turn_rate", {"vehicle": "unicycle"}),
    ("VehicleSpec", "heading_gain"): ("agents[0].vehicle.heading_gain", {"vehicle": "unicycle"}),
    ("VehicleSpec", "max_accel"): ("agents[0].vehicle.max_accel", {"vehicle": "double"}),
    ("AgentSpec", "weights"): ("agents[0].weights.task", {}),
    ("AgentSpec", "positions"): ("agents[0].positions[0][0]", {}),
    ("AgentSpec", "max_speed"): ("agents[0].max_speed", {}),
    ("AgentSpec", "altitude_gain"): ("agents[0].altitude_gain", {"aerial": True}),
    ("FootprintSpec", "ref_altitude"): ("footprints.aircam.ref_altitude", {"aerial": True}),
    ("TargetSpec", "positions"): ("targets[0].positions[0][1]", {}),
    ("TargetSpec", "velocity"): ("targets[0].velocity", {"x2": True}),
    ("TargetSpec", "waypoints"): ("targets[1].waypoints[0][0]", {"waypoints": True}),
    ("TargetSpec", "heading"): ("targets[0].heading", {}),
    ("TargetSpec", "appear"): ("targets[0].appear", {}),
    ("TargetSpec", "vanish"): ("targets[0].vanish", {}),
    ("RegionSpec", "center"): ("regions[0].center", {"region": True, "x2": True}),
    ("RegionSpec", "radius"): ("regions[0].radius", {"region": True}),
    ("RegionSpec", "vertices"): ("regions[1].vertices[0][0]", {"region": True}),
    ("RegionSpec", "bounds"): ("regions[2].bounds[0][1]", {"region": True}),
    ("RegionSpec", "level"): ("regions[0].level", {"region": True}),
    ("RegionSpec", "appear"): ("regions[0].appear", {"region": True}),
    ("RegionSpec", "vanish"): ("regions[0].vanish", {"region": True}),
    ("TaskSettings", "weight"): ("task.weight", {}),
    ("TaskSettings", "penalty_power"): ("task.penalty_power", {}),
    ("TaskSpec", "weight"): ("tasks[0].weight", {"tasks": True}),
    ("TaskSpec", "penalty_power"): ("tasks[0].penalty_power", {"tasks": True}),
    ("SimulationSpec", "dt"): ("simulation.dt", {}),
    ("SimulationSpec", "duration"): ("simulation.duration", {}),
    ("SimulationSpec", "stop_tolerance"): ("simulation.stop_tolerance", {}),
    ("SimulationSpec", "record_every"): ("simulation.record_every", {}),
    ("ReassignSpec", "agents"): ("events[0].reassign.agents[0]", {"reassign": True}),
    ("EventSpec", "time"): ("events[0].time", {"lose": True}),
    ("EventSpec", "lose"): ("events[0].lose[0]", {"lose": True}),
    ("LossesSpec", "rate"): ("losses.rate", {"losses": True}),
    ("LossesSpec", "seed"): ("losses.seed", {"losses": True}),
    ("LossesSpec", "start"): ("losses.start", {"losses": True}),
    ("SafetySpec", "min_separation"): ("safety.min_separation", {"safety": True}),
    ("SafetySpec", "hold_time"): ("safety.hold_time", {"safety": True}),
    ("SafetySpec", "vertical_separation"): (
        "safety.vertical_separation",
        {"safety": True, "aerial": True},
    ),
    ("ObstacleSpec", "center"): ("obstacles[0].center", {"obstacle": True, "x2": True}),
    ("ObstacleSpec", "radius"): ("obstacles[0].radius", {"obstacle": True}),
    ("ObstacleSpec", "vertices"): ("obstacles[1].vertices[0][1]", {"obstacle": True}),
    **{
        ("CommunicationSpec", k): (f"communication.{k}", {"comm": True})
        for k in ("range", "delay", "period", "max_age", "seed", "accuracy")
    },
}


def _base(extra: dict, tmp_path) -> dict:
    d = tomllib.loads(BASE)
    d["footprints"]["disk"] = {"shape": "disk", "radius": 1.0}
    np.save(tmp_path / "cam.npy", np.ones((5, 5)))
    d["footprints"]["cam"] = {"shape": "raster", "file": "cam.npy", "cell": 0.2}
    d["task"] = {"name": "task"}
    if "law" in extra:
        d["controller"]["law"] = extra["law"]
    if extra.get("vehicle") == "unicycle":
        d["agents"][0]["vehicle"] = {"model": "unicycle", "max_speed": 1.0, "max_turn_rate": 1.0}
    if extra.get("vehicle") == "double":
        d["agents"][0]["vehicle"] = {"model": "double_integrator", "max_accel": 1.0}
    if extra.get("waypoints"):
        d["targets"].append({"footprint": "sensor", "waypoints": [[0.0, 1.0, 1.0]]})
    if extra.get("region"):
        d["regions"] = [
            {"shape": "disk", "center": [0.0, 0.0], "radius": 1.0, "level": 0.5},
            {"shape": "polygon", "vertices": [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]},
            {"shape": "raster", "file": "cam.npy", "bounds": [[-1.0, 1.0], [-1.0, 1.0]]},
        ]
    if extra.get("tasks"):
        d["tasks"] = [{"name": "task", "targets": d.pop("targets")}]
        del d["task"]
    if extra.get("lose"):
        d["events"] = [{"time": 0.5, "lose": [1]}]
    if extra.get("reassign"):
        d["events"] = [{"time": 0.5, "reassign": {"agents": [1], "footprint": "disk"}}]
    if extra.get("losses"):
        d["losses"] = {"rate": 0.1, "seed": 1}
    if extra.get("safety"):
        d["safety"] = {"min_separation": 0.2}
    if extra.get("obstacle"):
        d["obstacles"] = [
            {"shape": "disk", "center": [0.0, 2.5], "radius": 0.2},
            {"shape": "polygon", "vertices": [[2.0, 2.0], [2.5, 2.0], [2.5, 2.5]]},
        ]
    if extra.get("comm"):
        d["communication"] = {"knowledge": "gossip", "range": 3.0, "delay": 1}
    if extra.get("aerial"):  # a camera that flies (issue 22)
        d["footprints"]["aircam"] = {"shape": "camera", "fov_deg": 60.0}
        d["agents"][0].update(footprint="aircam", altitudes=1.0,
                              vehicle={"min_altitude": 0.1, "max_altitude": 10.0})  # fmt: skip
    return d


def _set(d: dict, path: str, value) -> None:
    parts = re.findall(r"[^.\[\]]+|\[\d+\]", path)
    *head, last = parts
    node = d
    for p in head:
        node = node[int(p[1:-1])] if p.startswith("[") else node.setdefault(p, {})
    if last.startswith("["):
        node[int(last[1:-1])] = value
    else:
        node[last] = value


def _at_bound(limit: spec.Limit, side: str, integer: bool):
    value = limit.le if side == "max" else limit.ge
    return int(value) if integer else float(value)


CASES = [(k, s) for k, lim in _bounded_fields().items() if k in PLACES
         for s in ("max", "min") if s == "max" or lim.ge is not None]  # fmt: skip


@pytest.mark.parametrize(("key", "side"), CASES, ids=[f"{k[0]}.{k[1]}-{s}" for k, s in CASES])
def test_each_bounded_key_at_its_bound_keeps_the_arithmetic_finite(tmp_path, key, side):
    """Set at its bound, a key gives a clean refusal (one line naming a key) or a run whose
    arithmetic stays finite: no warning (numpy overflow, division, invalid value) is raised
    while loading or stepping, and any failure is a SimulationError, never another error."""
    limit = _bounded_fields()[key]
    path, extra = PLACES[key]
    d = _base(extra, tmp_path)
    integer = key in {("SimulationSpec", "record_every"), ("ReassignSpec", "agents"),
                      ("EventSpec", "lose"), ("LossesSpec", "seed"),
                      ("CommunicationSpec", "delay"), ("CommunicationSpec", "period"),
                      ("CommunicationSpec", "seed")}  # fmt: skip
    value = _at_bound(limit, side, integer)
    _set(d, path, [value, value] if extra.get("x2") else value)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            sc = scenario_from_dict(copy.deepcopy(d), source="m.toml", base_dir=tmp_path)
        except ScenarioError as exc:
            assert "\n" not in str(exc) and str(exc).startswith("m.toml: ")
            return
        try:
            res = simulate(sc, duration=min(sc.duration, 0.5), backend="reference")
        except SimulationError:
            return
    assert np.isfinite(res.cost).all() and np.isfinite(res.positions[-1][res.status[-1] == 1]).all()


# bounded keys that only a georeferenced mission takes (a GIS layer, a GeoTIFF region): their
# bounds are in the schema like every other key's; tests/test_geo_mission.py exercises them
ON_A_MAP = {("LayerSpec", "level"), ("RegionSpec", "band"), ("RegionSpec", "scale")}


def test_places_cover_every_bounded_key():
    assert set(PLACES) | ON_A_MAP == set(_bounded_fields())


LAW = 'law = "switching"'
AGENT = '[[agents]]\nfootprint = "sensor"\npositions = [[0.0, 0.0]]\n'
TARGET = '[[targets]]\nfootprint = "sensor"\npositions = [[0.0, 0.0]]\n'


@pytest.mark.parametrize(
    ("old", "new", "key", "needle"),
    [
        ("[controller]", '[[regions]]\nshape = "disk"\ncenter = [0.0, 0.0]\nradius = 1e308\n'
         "[controller]", "regions[0].radius", "must be <= 1e+13"),
        (LAW, LAW + "\ngamma = 1e308", "controller.gamma", "must be <= 1e+09"),
        ("[controller]", AGENT + "max_speed = 1e308\n[controller]", "agents[1].max_speed",
         "must be <= 1e+12"),
        ("[controller]", "[task]\npenalty_power = 1e6\n[controller]", "task.penalty_power",
         "must be <= 64"),
        ("[controller]", TARGET + "velocity = [1e300, 0.0]\n[controller]",
         "targets[1].velocity[0]", "must be <= 1e+12"),
        ("[controller]", AGENT + "headings = 1e300\n[controller]", "agents[1].headings",
         "within ±1e+06"),
        ("[controller]", "[task]\nsigma = 1e300\n[controller]", "task.sigma", "must be <= 1e+06"),
    ],
)  # fmt: skip
def test_past_a_bound_the_key_and_the_reason_are_named(tmp_path, old, new, key, needle):
    path = tmp_path / "m.toml"
    assert old in BASE
    path.write_text(BASE.replace(old, new, 1))
    line = _one_error(_invoke("validate", path), 2, f"m.toml: {key}: ", needle)
    assert re.search(r"\): \w|: .{20,}", line), line  # "(got ...): <why>"


@pytest.mark.slow
def test_a_cost_that_vanishes_at_t0_is_refused_by_run(tmp_path):
    """Every term in bounds, yet max(0, E)^64 underflows to 0 on every uncovered cell: the
    target is already covered by agent 0 sitting on it, the faint region's 1e-6^64 is 0. The
    analytic check passes (the target's peak is 1), the fields at t = 0 tell."""
    text = BASE.replace("[[-2.0, -2.0], [2.0, -2.0]]", "[[0.5, 0.5], [2.0, -2.0]]")
    text += '\n[task]\npenalty_power = 64.0\n[[regions]]\nshape = "disk"\ncenter = [-2.0, 2.0]\n'
    text += "radius = 0.8\nlevel = 1e-6\n"
    path = tmp_path / "m.toml"
    path.write_text(text)
    assert _invoke("validate", path).exit_code == 0  # needs the fields: only a run can tell
    out = tmp_path / "o"
    line = _one_error(_invoke("run", path, "--out", out), 2, "task.penalty_power",
                      "the cost vanishes at t = 0", "no agent would move")  # fmt: skip
    assert "m.toml" in line and not out.exists()
    # raising the region's level makes the cost representable: the same mission runs
    path.write_text(text.replace("level = 1e-6", "level = 0.5"))
    assert _invoke("run", path, "--out", out, "-q").exit_code == 0


def test_the_analytic_check_refuses_an_underflowing_peak(tmp_path):
    path = tmp_path / "m.toml"
    text = BASE.replace("radius = 1.6", "radius = 1.6\namplitude = 1e-6")
    path.write_text(text + "\n[task]\npenalty_power = 64.0\n")
    _one_error(_invoke("validate", path), 2, "task.penalty_power", "the cost vanishes at t = 0")


@pytest.mark.parametrize(
    ("value", "needle"),
    [("inf", "must be a finite number of seconds"), ("nan", "must be a finite number"),
     ("1e300", "would take 1e+301 steps")],
)  # fmt: skip
@pytest.mark.parametrize("command", ["run", "compare"])
def test_duration_out_of_range_is_refused_in_one_short_line(tmp_path, command, value, needle):
    path = tmp_path / "m.toml"
    path.write_text(BASE)
    res = _invoke(command, path, "--out", tmp_path / "o", "--duration", value)
    if value == "nan" and res.exit_code == 2 and "--duration" in res.stderr:
        line = messages(res.stderr)[-1]  # click refuses nan itself (not in the range)
    else:
        line = _one_error(res, 2, "--duration", needle)
    assert len(line) < 200 and not re.search(r"\d{16}", line)


def test_budget_counts_are_readable_at_any_size():
    from dfswarm.output.budget import _count

    assert _count(1234567) == "1,234,567"
    assert _count(2 * 10**301) == "2e+301"


# ------------------------------------------------------------------ files
def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "m.toml"
    path.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    res = _invoke("validate", path)
    assert res.exit_code == 0 and "ok (2 agents" in res.stdout, res.output


def test_odd_files_are_named_for_what_they_are(tmp_path):
    text = BASE.replace(
        '[[agents]]', '[footprints.cam]\nshape = "raster"\nfile = "/dev/zero"\ncell = 0.1\n\n'
        '[[agents]]', 1)  # fmt: skip
    path = tmp_path / "m.toml"
    path.write_text(text)
    _one_error(_invoke("validate", path), 2, "footprints.cam.file",
               "not a regular file: /dev/zero is a character device")  # fmt: skip
    _one_error(_invoke("validate", "/dev/zero"), 2, "not a regular file (a character device)")
    _one_error(_invoke("validate", tmp_path), 2, "not a regular file (a directory)")
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # opening it would block: it must not be opened
    _one_error(_invoke("validate", fifo), 2, "not a regular file (a named pipe)")
    (tmp_path / "sub").mkdir()
    path.write_text(text.replace("/dev/zero", "sub"))
    _one_error(_invoke("validate", path), 2, "is a directory")


def test_a_huge_scenario_file_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from dfswarm.mission import load

    monkeypatch.setattr(load, "MAX_FILE_BYTES", 1000)
    path = tmp_path / "m.toml"
    path.write_text(BASE + "#" * 2000 + "\n")
    _one_error(_invoke("validate", path), 2, "too large for a scenario file", "2,")


# ------------------------------------------------------------------ what reaches the terminal
def test_control_characters_in_a_name_are_printed_escaped(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(BASE.replace('name = "tiny"', 'name = "ti\\u0000n\\u001b[31my"'))
    res = _invoke("run", path, "--out", tmp_path / "o", "-q")
    assert res.exit_code == 0, res.output
    assert "\x00" not in res.output and "\x1b" not in res.output
    assert res.stdout.startswith("ti\\x00n\\x1b[31my: final cost")
    assert "warning" not in res.output  # no "Glyph missing" from the figure's title either
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["scenario"] == "ti\x00n\x1b[31my"  # the data keeps the name as written


def test_a_warning_is_one_line_without_a_source_path(monkeypatch, tmp_path):
    from dfswarm.mission import load

    real = load.load_scenario

    def noisy(source):
        np.float64(1e308) * np.float64(10.0)  # numpy: "overflow encountered in scalar multiply"
        np.float64(1e308) * np.float64(10.0)  # the same warning twice: said once
        warnings.warn("something odd\non two lines", UserWarning, stacklevel=1)
        return real(source)

    monkeypatch.setattr(load, "load_scenario", noisy)
    path = tmp_path / "m.toml"
    path.write_text(BASE)
    res = _invoke("validate", path)
    assert res.exit_code == 0, res.output
    lines = res.stderr.strip().splitlines()
    assert lines == ["warning: overflow encountered in scalar multiply",
                     "warning: something odd on two lines"]  # fmt: skip


def test_an_internal_error_has_its_own_exit_status(monkeypatch, tmp_path):
    from dfswarm.mission import load

    def broken(source):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(load, "load_scenario", broken)
    line = _one_error(_invoke("validate", tmp_path / "m.toml"), common.EXIT_INTERNAL,
                      "internal error (ZeroDivisionError: a bug)")  # fmt: skip
    assert common.EXIT_INTERNAL == 70 and "DFSWARM_DEBUG=1" in line
    codes = {common.EXIT_WRITE_FAILED, common.EXIT_BAD_INPUT, common.EXIT_RUN_FAILED,
             common.EXIT_INTERRUPTED, common.EXIT_INTERNAL}  # fmt: skip
    assert len(codes) == 5 and 4 not in codes  # 4 is the sweep's lost cluster


# ------------------------------------------------------------------ show --out
@pytest.mark.parametrize("name", bundled_scenarios())
def test_show_out_writes_a_scenario_that_validates(tmp_path, name):
    res = _invoke("show", name, "--out", tmp_path / "d")
    assert res.exit_code == 0, res.output
    res = _invoke("validate", tmp_path / "d" / f"{name}.toml")
    assert res.exit_code == 0, res.output


def test_plain_show_names_the_files_to_fetch(tmp_path):
    res = _invoke("show", "camera")
    first, rest = res.stdout.split("\n", 1)
    assert first.startswith("# It reads camera.png beside this file")
    assert "dfswarm show camera --out DIR" in first
    from dfswarm.mission.load import bundled_path

    assert rest == bundled_path("camera").read_text()  # the file itself, unchanged
    assert tomllib.loads(res.stdout)["name"] == "camera"  # the comment keeps it valid TOML
    assert _invoke("show", "example").stdout == bundled_path("example").read_text()


def test_show_out_refuses_to_replace_files(tmp_path):
    assert _invoke("show", "camera", "--out", tmp_path).exit_code == 0
    _one_error(_invoke("show", "camera", "--out", tmp_path), 2, "already exists", "--overwrite")
    assert _invoke("show", "camera", "--out", tmp_path, "--overwrite").exit_code == 0
    (tmp_path / "file").write_text("x")
    _one_error(_invoke("show", "camera", "--out", tmp_path / "file"), 2, "not a directory")


# ------------------------------------------------------------------ progress
class _Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_plain_progress_lines_every_10_percent_or_10_s(monkeypatch):
    """Off a terminal: nothing in the first 2 s, then a line per 10 % or per 10 s, whichever
    comes first, and a last line at the end."""
    clock = _Clock()
    monkeypatch.setattr(common.time, "monotonic", clock)
    out = io.StringIO()
    p = common.Progress("run", total=1000, stream=out)
    for step in range(1, 1001):
        clock.t += 0.001 if step <= 100 else 0.5  # 0.1 s for the first 10 %, then slow
        p(step, 1000)
    p.close()
    lines = out.getvalue().splitlines()
    assert all(ln.startswith("run: ") for ln in lines)
    done = [int(re.search(r"\(([\d,]+)/", ln).group(1).replace(",", "")) for ln in lines]
    assert done[0] > 100  # the first 10 % took under 2 s: not said then
    # 900 steps at 0.5 s = 450 s: a line every 10 s (20 steps), none more often than that
    times = [int(re.search(r", (\d+) s\)", ln).group(1)) for ln in lines]
    assert all(0 < b - a <= 10 for a, b in itertools.pairwise(times))
    assert lines[-1] == "run: 100 % (1,000/1,000 steps, 450 s)"


def test_progress_on_a_terminal_is_a_bar_and_quiet_when_disabled():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    with common.Progress("run", total=10, stream=tty) as p:
        for k in range(1, 11):
            p(k, 10)
    assert "\r" in tty.getvalue() and "run: " in tty.getvalue()  # tqdm's bar, redrawn
    off = io.StringIO()
    with common.Progress("run", total=10, stream=off, enabled=False) as p:
        p(10, 10)
    assert off.getvalue() == ""


def test_a_phase_says_what_it_does_only_when_it_takes_long():
    out = io.StringIO()
    with common.phase("quick", stream=out, after=60.0):
        pass
    assert out.getvalue() == ""
    with common.phase("slow", stream=out, after=0.0):
        deadline = 100
        while "slow ..." not in out.getvalue() and deadline:  # the timer thread has spoken
            deadline -= 1
            common.threading.Event().wait(0.05)
    lines = out.getvalue().splitlines()
    assert lines[0] == "slow ..." and re.fullmatch(r"slow: done \(\d+ s\)", lines[1])


def test_reproduce_and_compare_say_what_they_do(tmp_path):
    res = _invoke("compare", "fig4a", "--laws", "switching,lloyd", "--duration", "1", "--out",
                  tmp_path / "c")  # fmt: skip
    assert res.exit_code == 0, res.output
    said = res.stderr.splitlines()
    assert "running switching (1/2) ..." in said and "running lloyd (2/2) ..." in said
    assert "writing comparison.md, comparison.json, comparison.png" in said
    assert math.isfinite(json.loads((tmp_path / "c" / "comparison.json").read_text())
                         ["rows"][0]["final_cost"])  # fmt: skip


def test_names_are_bounded_and_long_keys_shortened_in_messages(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(BASE.replace('name = "tiny"', 'name = "' + "x" * 201 + '"'))
    _one_error(_invoke("validate", path), 2, "m.toml: name: takes at most 200 characters (got 201)")
    path.write_text(BASE.replace("[footprints.sensor]", "[footprints." + "s" * 5000 + "]"))
    line = _one_error(_invoke("validate", path), 2, "the name takes at most 200 characters")
    assert len(line) < 250 and '"' + "s" * 57 + '..."' in line
    path.write_text(BASE.replace("[footprints.sensor]", '[footprints.""]'))
    _one_error(_invoke("validate", path), 2, 'footprints."": the name must not be empty')
