"""The mission round trip (``dfswarm.mission.dump``): a scenario dumped to TOML (and its data
files) loads back equal, field by field and array by array, and runs the same, bit for bit:
every bundled scenario, a scenario built in Python that uses every key of the format, and the
live page's save. What a file cannot say is refused in one line."""

from __future__ import annotations

import dataclasses
import itertools
import re
import tomllib

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.mission.dump import DumpError, save_scenario, scenario_files
from dfswarm.mission.toml_writer import Inline, dumps
from scenario_equality import differences

BUNDLED = dfs.bundled_scenarios()
STEPS = 8  # a short run of each bundled scenario (the whole runs: the slow test)
LONE_NUMBER = re.compile(r"^\s*[-+0-9.e]+,?\s*$")  # a line holding one number and nothing else


def _one_number_per_line(text: str) -> bool:
    """Two lines in a row that hold one number each (how tomli-w writes every array)."""
    lone = [bool(LONE_NUMBER.match(ln)) for ln in text.splitlines()]
    return any(a and b for a, b in itertools.pairwise(lone))


def _round_trip(sc, tmp_path, stem="mission"):
    path = save_scenario(sc, tmp_path / f"{stem}.toml")
    return path, dfs.load_scenario(path)


def _same_run(a, b, **kw) -> None:
    ra, rb = dfs.simulate(a, **kw), dfs.simulate(b, **kw)
    for key in ("time", "positions", "headings", "cost", "task_cost", "mode", "status",
                "membership", "target_positions"):  # fmt: skip
        assert np.array_equal(getattr(ra, key), getattr(rb, key), equal_nan=True), key


# --------------------------------------------------------------------------- bundled
@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_scenario_loads_back_equal(name, tmp_path):
    sc = dfs.load_scenario(name)
    path, back = _round_trip(sc, tmp_path, name)
    assert differences(sc, back) == []
    text = path.read_text()
    assert not _one_number_per_line(text)  # compact arrays
    doc = tomllib.loads(text)
    files = sorted(p.name for p in tmp_path.iterdir())
    named = re.findall(r'(?:file|sigma) = "([^"]+)"', text)
    assert files == sorted([path.name, *named])  # every data file it names is beside it
    _same_run(sc, back, duration=STEPS * sc.dt)
    assert doc["name"] == name


def test_the_data_files_carry_the_rasters_exactly(tmp_path):
    cam = dfs.load_scenario("camera")  # an oriented raster footprint read from a PNG
    _, back = _round_trip(cam, tmp_path, "cam")
    a, b = cam.footprints["camera"], back.footprints["camera"]
    assert np.array_equal(a.values, b.values) and b.oriented and b.source.endswith(".npy")
    demand = dfs.load_scenario("swarm40")  # a raster region read from a PNG
    _, back = _round_trip(demand, tmp_path, "s40")
    assert np.array_equal(demand.tasks[0].regions[0].image, back.tasks[0].regions[0].image)


@pytest.mark.slow
@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_run_is_the_same_after_the_round_trip(name, tmp_path):
    sc = dfs.load_scenario(name)
    _same_run(sc, _round_trip(sc, tmp_path, name)[1])


# --------------------------------------------------------------------------- built in Python
def _everything() -> dfs.Scenario:
    """A mission built in code that uses every kind of term the file format has."""
    rng = np.random.default_rng(3)
    grid = dfs.Grid(((-10, 10), (-8, 8)), 0.25)
    g = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    disk = dfs.DiskFootprint(0.8, 1.2)
    ras = dfs.RasterFootprint(rng.random((7, 5)), 0.3, oriented=True)
    path = np.array([[0, -5, -5], [10, 5, -5.0]])
    survey = dfs.Task(
        "survey",
        targets=[
            dfs.Target(g, (1.0, 2.0)),
            dfs.Target(g, (3.0, -2.0), velocity=(0.1, 0.0), schedule=dfs.Schedule(2.0, 30.0)),
            dfs.Target(disk, (-5.0, -5.0), waypoints=path, heading=0.3),
        ],
        regions=[
            dfs.PolygonRegion(np.array([[-9, -7], [-6, -7], [-6, -4.0]]), 0.5),
            dfs.RasterRegion(rng.random((9, 11)), 0.7, ((-9, -1), (0, 7)), dfs.Schedule(5.0)),
        ],
        weight=2.0,
        penalty=dfs.HingePenalty(3.0),
        sigma=rng.random(grid.shape) + 0.5,
    )
    track = dfs.Task("track", [dfs.Target(ras, (5.0, 5.0))], [dfs.DiskRegion((-3, 3), 1.5, 0.4)],
                     sigma=0.5)  # fmt: skip
    unicycle = dfs.Unicycle(max_speed=2.0, max_turn_rate=1.0, min_speed=0.1)
    groups = [
        dfs.AgentGroup(
            np.array([[-8, -6], [-7, -6.0]]),
            {"survey": g, "track": ras},
            primary="survey",
            max_speed=2.0,
            headings=np.array([0.1, 0.2]),
            name="a",
            vehicle=unicycle,
        ),
        dfs.AgentGroup(
            np.array([[8, 6.0]]),
            {"survey": disk},
            weights={"survey": 0.5},
            law=dfs.LloydLaw(lloyd_gain=0.7),
            vehicle=dfs.DoubleIntegrator(max_accel=1.0, max_speed=1.5),
        ),
        dfs.AgentGroup(
            np.array([[0, 6.0]]),
            {"track": ras},
            law=dfs.make_law("ergodic", ergodic_coefficients=5, ergodic_speed=1.5),
        ),
        dfs.AgentGroup(
            np.array([[0, -6.0]]), {"track": g}, law=dfs.make_law("assignment", assign_gain=1.5)
        ),
    ]
    joins = dfs.AgentGroup(np.array([[4, 4.0]]), {"track": g},
                           law=dfs.GradientLaw(alpha=2.0, alpha_heading=0.5))  # fmt: skip
    events = [dfs.Event(3.0, lose=(1,)), dfs.Event(2.0, add=joins),
              dfs.Event(4.0, reassign=(0,), tasks={"track": g}, primary="track")]  # fmt: skip
    zones = (dfs.DiskZone((5, -5), 1.0), dfs.PolygonZone(np.array([[-2, -2], [0, -2], [0, 0.0]])))
    return dfs.Scenario(
        grid=grid,
        agents=groups,
        tasks=[survey, track],
        law=dfs.make_law("switching", gamma=0.3, beta=5.0, cruise_speed=0.0),
        dt=0.1,
        duration=6.0,
        stop_tolerance=1e-3,
        record_every=2,
        events=events,
        random_losses=dfs.RandomLosses(0.01, 3, 1.0),
        communication=dfs.Communication("gossip", 4.0, 0.1, 1, 2, 3.0, 5),
        name="everything",
        footprints={"gauss": g, "disk": disk, "camera": ras},
        notes='a "quoted"\nnote in two lines\twith a tab',
        safety=dfs.SafetyConfig(0.3, zones, decay=0.3, hold_time=2.0),
    )


@pytest.mark.slow
def test_a_scenario_built_in_python_loads_back_equal_and_runs_the_same(tmp_path):
    sc = _everything()
    _, back = _round_trip(sc, tmp_path)
    assert differences(sc, back) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "mission.footprint-camera.npy", "mission.region-0-1.npy", "mission.sigma-0.npy",
        "mission.toml"]  # fmt: skip
    _same_run(sc, back)


def test_unnamed_footprints_and_a_lone_footprint_are_named(tmp_path):
    sensor = dfs.GaussianFootprint(amplitude=1.0, sigma=1.0, radius=2.0)  # the README's mission
    task = dfs.Task("task", targets=[dfs.Target(sensor, (5.0, 5.0)), dfs.Target(sensor, (-5, 2))])
    sc = dfs.Scenario(
        grid=dfs.Grid(bounds=((-10, 10), (-10, 10)), spacing=0.05),
        agents=[dfs.AgentGroup(np.array([[9.0, 4.0], [-7.5, 9.5]]), sensor)],
        tasks=[task],
        law=dfs.SwitchingLaw(gamma=0.4, neighborhood=2.0, gradient=dfs.GradientLaw(alpha=1.0)),
        duration=2.0,
    )
    _, back = _round_trip(sc, tmp_path)
    assert list(back.footprints) == ["footprint0"]  # one DF, used by agents and targets
    assert differences(sc, back) == ["scenario.footprints: keys [] != ['footprint0']"]
    _same_run(sc, back)


def test_the_comparison_sees_a_change():
    """The equality the tests above assert could fail: one gain, one array element."""
    sc = dfs.load_scenario("hetero")
    other = dataclasses.replace(sc, law=dfs.make_law("switching", gamma=0.41))
    assert differences(sc, other) == [
        "scenario.law.gamma: 0.4 != 0.41",
        "scenario.controller['gamma']: 0.4 != 0.41",  # the law's gains are the controller's
    ]
    pos = sc.agents[0].positions.copy()
    pos[1, 0] += 1e-15
    moved = dataclasses.replace(sc, agents=[dataclasses.replace(sc.agents[0], positions=pos),
                                            sc.agents[1]])  # fmt: skip
    assert differences(sc, moved) == ["scenario.agents[0].positions: arrays differ ((4, 2) vs "
                                      "(4, 2))"]  # fmt: skip


# --------------------------------------------------------------------------- refusals
class _Square(dfs.GaussianFootprint):
    """A user's footprint class: its evaluation is not the Gaussian's."""


class _Tuned(dfs.SwitchingLaw):
    """A user's law class with a built-in law's name."""


def _with(sc: dfs.Scenario, **task_changes) -> dfs.Scenario:
    return dataclasses.replace(sc, tasks=[dataclasses.replace(sc.tasks[0], **task_changes)])


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda sc: _with(sc, sigma=lambda x, y: 1 + 0 * x), "sigma given as a function"),
        (lambda sc: _with(sc, targets=[dfs.Target(_Square(1, 1), (0, 0))]),
         "a _Square footprint cannot be written"),
        (lambda sc: dataclasses.replace(sc, law=object()), "a object law cannot be written"),
        (lambda sc: dataclasses.replace(sc, law=_Tuned()), "a _Tuned law cannot be written"),
        (lambda sc: _with(sc, sigma=np.ones((3, 3))), "must have the grid's shape"),
    ],
)  # fmt: skip
def test_what_a_file_cannot_say_is_refused_in_one_line(change, message):
    with pytest.raises(DumpError, match=message) as err:
        scenario_files(change(dfs.load_scenario("example")))
    assert "\n" not in str(err.value)


def test_a_group_law_the_loader_would_complete_differently_is_refused():
    sc = dfs.load_scenario("example")  # [controller] is a switching law with alpha_heading unset
    top = dfs.make_law("gradient", alpha=1.0, alpha_heading=0.5)
    group = dataclasses.replace(sc.agents[0], law=dfs.GradientLaw(alpha=2.0))  # heading: alpha
    changed = dataclasses.replace(sc, law=top, agents=[group, *sc.agents[1:]])
    with pytest.raises(DumpError, match="leaves gains unset"):
        scenario_files(changed)


def test_save_refuses_a_mission_the_loader_refuses_and_writes_nothing(tmp_path):
    sc = dfs.load_scenario("example")
    outside = dataclasses.replace(sc.agents[0], positions=np.array([[50.0, 0.0]]), headings=None)
    with pytest.raises(dfs.ScenarioError, match=r"agents\[0\]\.positions\[0\]: outside"):
        save_scenario(dataclasses.replace(sc, agents=[outside]), tmp_path / "m.toml")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- the writer
def test_the_writer_reads_back_exactly_with_awkward_strings_and_keys():
    doc = {
        "name": 'q"uote \\ back\nnew\ttab \x00 nul \x7f del é ✓',
        "odd key": 1,
        "t": {"x.y": [0.1, 1e-300, -2.5e17, 5e-324], "m": Inline({"a b": "c", "d": 2})},
        "rows": [{"p": [[float(i), i / 3] for i in range(40)]}, {"p": [[1.0, 2.0]]}],
        "flag": True,
    }
    text = dumps(doc, header="a header\nin two lines")
    assert text.startswith("# a header\n# in two lines\n")
    assert tomllib.loads(text) == {**doc, "t": {**doc["t"], "m": dict(doc["t"]["m"])}}
    assert max(len(ln) for ln in text.splitlines()) <= 100
    assert not _one_number_per_line(text)
    tomli_w_text = "p = [\n    [\n        1.0,\n        2.0,\n    ],\n]\n"  # tomli_w.dumps 1.2.0
    assert _one_number_per_line(tomli_w_text)  # the check can fail


# --------------------------------------------------------------------------- the live save
@pytest.mark.parametrize("name", BUNDLED)
def test_the_live_save_gives_back_the_mission(name, tmp_path):
    from dfswarm.apps.live.export import mission_files
    from dfswarm.apps.live.session import LiveMission

    sc = dfs.load_scenario(name)
    files = mission_files(LiveMission(sc, max_agents=1000), "m")
    for fname, data in files.items():
        (tmp_path / fname).write_bytes(data)
    back = dfs.load_scenario(tmp_path / "m.toml")
    # the save renames the mission and leaves out events still to come (the file says so)
    assert back.name == f"{name}-live"
    assert differences(dataclasses.replace(sc, name=back.name, notes=back.notes, events=()),
                       back) == []  # fmt: skip


def test_the_live_save_of_safety_mid_run_keeps_the_filter_and_the_poses(tmp_path):
    from dfswarm.apps.live.export import mission_files
    from dfswarm.apps.live.session import LiveMission

    m = LiveMission(dfs.load_scenario("safety"), max_agents=1000)
    m.advance(40)
    files = mission_files(m, "m")
    (tmp_path / "m.toml").write_bytes(files["m.toml"])
    back = dfs.load_scenario(tmp_path / "m.toml")
    assert back.safety is not None and differences(back.safety, m.scenario.safety) == []
    assert np.array_equal(back.initial_positions, m.state.positions)
    assert np.array_equal(back.initial_headings, m.state.headings)
