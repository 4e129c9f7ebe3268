"""Scenario files: the bundled example, building from a dict, a multi-task file, and every kind
of bad input refused with one line naming the file, the key path and the problem."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core.footprints import DiskFootprint, GaussianFootprint, RasterFootprint
from dfswarm.core.tasks import DiskRegion, PolygonRegion, RasterRegion
from dfswarm.mission.load import (
    ScenarioError,
    bundled_path,
    bundled_scenarios,
    key_path,
    load_scenario,
    scenario_from_dict,
)
from dfswarm.sim.laws import GradientLaw, PotentialLaw, SwitchingLaw


# --------------------------------------------------------------------------- the example
def test_example_is_bundled_and_loads_as_written():
    assert "example" in bundled_scenarios()
    assert bundled_path("example").name == "example.toml"
    sc = load_scenario("example")
    assert sc.name == "example"
    assert sc.source.endswith("example.toml")
    assert sc.notes.startswith("Five agents")
    assert sc.grid.bounds == ((-10.0, 10.0), (-10.0, 10.0))
    assert sc.grid.shape == (200, 200)
    assert [g.name for g in sc.agents] == ["north", "south"]
    assert sc.n_agents == 5
    np.testing.assert_allclose(sc.agents[1].positions, [[-8.0, -8.0], [8.0, -9.0]])
    assert all(g.max_speed == pytest.approx(2.0) for g in sc.agents)
    assert all(g.law is None for g in sc.agents)  # the mission's law applies
    fp = sc.footprints["sensor"]
    assert isinstance(fp, GaussianFootprint)
    assert (fp.amplitude, fp.sigma, fp.radius) == pytest.approx((1.0, 1.0, 2.0))
    assert sc.task_names == ["task"]
    (task,) = sc.tasks
    np.testing.assert_allclose(sc.target_positions(0.0), [[-4, 4], [3, 5], [-5, -3]])
    assert all(t.footprint is fp for t in task.targets)
    (region,) = task.regions
    assert isinstance(region, DiskRegion)
    assert region.center == pytest.approx((4.0, -4.0))
    assert (region.radius, region.level) == pytest.approx((1.5, 0.5))
    assert isinstance(sc.law, SwitchingLaw)
    assert (sc.law.gamma, sc.law.neighborhood, sc.law.gradient.alpha) == pytest.approx(
        (0.4, 2.0, 1.0)
    )
    assert (sc.dt, sc.duration) == pytest.approx((0.05, 40.0))
    assert sc.stop_tolerance is None and not sc.events and sc.random_losses is None


@pytest.mark.slow
def test_example_converges_quickly():
    # the example is meant to show the method working: 90 % of its cost is gone by t = 10 s
    # (of its 40 s; the full run ends near 1 % of the start)
    sc = load_scenario("example")
    res = dfs.simulate(sc, duration=10.0)
    assert res.cost[0] > 1.0
    assert res.cost[-1] < 0.1 * res.cost[0]


def test_load_by_path_resolves_like_by_name():
    by_path = load_scenario(bundled_path("example"))
    assert by_path.n_agents == 5
    assert by_path.cost(by_path.initial_positions) == pytest.approx(
        load_scenario("example").cost(by_path.initial_positions), rel=1e-12
    )


# --------------------------------------------------------------------------- a dict
def _mission() -> dict:
    return {
        "name": "from-dict",
        "description": "built in a test",
        "domain": {"bounds": [[0, 10], [-5.0, 5.0]], "spacing": 0.5},
        "footprints": {
            "sensor": {"shape": "gaussian", "sigma": 1.0, "radius": 2.0, "amplitude": 2},
            "blob": {"shape": "disk", "radius": 1.5, "edge": 0.25},
        },
        "agents": [
            {"footprint": "sensor", "positions": [[1.0, 1.0], [9, -4]], "headings": [0.5, 1.0]},
            {
                "footprint": "blob",
                "positions": [[5.0, 0.0]],
                "max_speed": 1.5,
                "name": "heavy",
                "controller": {"alpha": 3.0},
            },
        ],
        "targets": [{"footprint": "sensor", "positions": [[2.0, 2.0], [8.0, 3.0]]}],
        "regions": [
            {"shape": "polygon", "vertices": [[4, -4], [6, -4], [5, -2]], "level": 0.7},
        ],
        "task": {"name": "cover", "weight": 2.0, "penalty_power": 3.0, "sigma": 0.5},
        "controller": {"law": "gradient", "alpha": 0.5, "alpha_heading": 0.2},
        "simulation": {"dt": 0.1, "duration": 2.0, "stop_tolerance": 1e-4, "record_every": 2},
    }


def test_scenario_from_dict_builds_what_the_dict_says():
    sc = scenario_from_dict(_mission(), source="<test>")
    assert sc.name == "from-dict" and sc.notes == "built in a test" and sc.source == "<test>"
    assert sc.grid.shape == (20, 20)
    assert sc.task_names == ["cover"]
    task = sc.tasks[0]
    assert task.weight == pytest.approx(2.0)
    assert task.penalty.power == pytest.approx(3.0)
    assert task.sigma == pytest.approx(0.5)
    assert len(task.targets) == 2 and isinstance(task.regions[0], PolygonRegion)
    assert task.regions[0].level == pytest.approx(0.7)
    g0, g1 = sc.agents
    np.testing.assert_allclose(g0.headings, [0.5, 1.0])
    assert g0.task_footprints("cover")["cover"] is sc.footprints["sensor"]
    assert sc.footprints["sensor"].amplitude == pytest.approx(2.0)
    blob = sc.footprints["blob"]
    assert isinstance(blob, DiskFootprint) and blob.edge == pytest.approx(0.25)
    assert g1.name == "heavy" and g1.max_speed == pytest.approx(1.5)
    assert isinstance(sc.law, GradientLaw)
    assert (sc.law.alpha, sc.law.alpha_heading) == pytest.approx((0.5, 0.2))
    # the group's own gain, the mission's law and its other gains
    assert isinstance(g1.law, GradientLaw)
    assert (g1.law.alpha, g1.law.alpha_heading) == pytest.approx((3.0, 0.2))
    assert (sc.dt, sc.duration, sc.stop_tolerance) == pytest.approx((0.1, 2.0, 1e-4))
    assert sc.record_every == 2
    # the built scenario computes: the cost of the start is positive and finite
    assert 0.0 < sc.cost(sc.initial_positions) < math.inf


def test_group_controller_falls_back_to_mission_gains_then_defaults():
    data = _mission()
    data["controller"] = {"law": "switching", "gamma": 0.3}
    data["agents"][1]["controller"] = {"alpha": 2.0, "beta": 5.0}
    sc = scenario_from_dict(data)
    law = sc.agents[1].law
    assert isinstance(law, SwitchingLaw)
    assert (law.gamma, law.gradient.alpha, law.potential.beta) == pytest.approx((0.3, 2.0, 5.0))
    assert law.neighborhood == pytest.approx(SwitchingLaw().neighborhood)
    data["agents"][1]["controller"] = {"law": "potential", "gamma_pf": 2.0}
    law = scenario_from_dict(data).agents[1].law
    assert isinstance(law, PotentialLaw) and law.gamma_pf == pytest.approx(2.0)


def test_defaults_name_from_file_stem_and_default_law(tmp_path):
    data = _mission()
    del data["name"], data["controller"], data["simulation"], data["task"]
    sc = scenario_from_dict(data, source=str(tmp_path / "patrol.toml"))
    assert sc.name == "patrol"
    assert sc.task_names == ["task"]
    assert isinstance(sc.law, SwitchingLaw) and (sc.dt, sc.duration) == pytest.approx((0.05, 40))


# --------------------------------------------------------------------------- multi-task
MULTI = """
name = "teams"
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.5

[footprints.wide]
shape = "gaussian"
sigma = 2.0
radius = 4.0
[footprints.narrow]
shape = "disk"
radius = 1.0
[footprints.cam]
shape = "raster"
file = "cam.npy"
cell = 0.5
oriented = true
scale = 2.0

[[tasks]]
name = "survey"
weight = 1.0
sigma = "need.png"
[[tasks.regions]]
shape = "disk"
center = [0.0, 0.0]
radius = 3.0
level = 0.5
[[tasks.targets]]
footprint = "wide"
positions = [[5.0, 5.0]]
appear = 2.0
vanish = 8.0

[[tasks]]
name = "track"
weight = 0.5
penalty_power = 2.5
[[tasks.targets]]
footprint = "narrow"
waypoints = [[0.0, -5.0, -5.0], [10.0, 5.0, -5.0]]
[[tasks.targets]]
footprint = "narrow"
positions = [[-6.0, 6.0]]
velocity = [0.5, 0.0]

[[agents]]
name = "surveyors"
tasks = { survey = "wide" }
positions = [[-8.0, -8.0], [8.0, 8.0]]
[agents.controller]
law = "gradient"
alpha = 2.0

[[agents]]
name = "trackers"
tasks = { track = "cam", survey = "narrow" }
primary = "track"
positions = [[0.0, 8.0]]
headings = 1.5
max_speed = 2.0

[controller]
law = "switching"
alpha = 0.5
alpha_heading = 0.25

[simulation]
dt = 0.1
duration = 0.5

[[events]]
time = 0.3
lose = [3]

[[events]]
time = 0.1
lose = [0]
add = { tasks = { track = "narrow" }, positions = [[1.0, 1.0]], name = "reserve" }
reassign = { agents = [1, 3], tasks = { track = "narrow" }, primary = "track" }

[losses]
rate = 0.01
seed = 3
start = 1.0
"""


def _write_multi_files(tmp_path) -> None:
    from PIL import Image

    cam = np.zeros((3, 5))
    cam[1, 2:] = 1.0  # a forward-looking strip: centre row, from the agent to the right
    np.save(tmp_path / "cam.npy", cam)
    need = np.full((4, 4), 255, dtype=np.uint8)
    need[:, :2] = 0  # left half of the domain: σ = 0
    Image.fromarray(need, mode="L").save(tmp_path / "need.png")
    (tmp_path / "teams.toml").write_text(MULTI)


def test_multi_task_file_builds_teams_events_losses_and_rasters(tmp_path):
    _write_multi_files(tmp_path)
    sc = load_scenario(tmp_path / "teams.toml")
    assert sc.task_names == ["survey", "track"]
    survey, track = sc.tasks
    assert (survey.weight, track.weight, track.penalty.power) == pytest.approx((1.0, 0.5, 2.5))
    # σ image (greyscale, stretched over the domain): 0 on the left, 1 on the right
    sig = np.asarray(survey.sigma)
    assert sig.shape == sc.grid.shape
    X, _ = sc.grid.mesh()
    # (pixel centres at x = ±2.5, ±7.5; linear in between)
    assert np.all(sig[X < -2.5] < 1e-9) and np.all(sig[X > 2.5] > 1 - 1e-9)
    # a target that appears and vanishes, a moving one on waypoints, one at constant velocity
    (pop,) = survey.targets
    assert (pop.schedule.appear, pop.schedule.vanish) == pytest.approx((2.0, 8.0))
    assert sc.target_positions(0.0).shape == (2, 2)  # the survey target is not there yet
    assert sc.target_positions(5.0).shape == (3, 2)
    way, drift = track.targets
    np.testing.assert_allclose(way.position_at(5.0), [0.0, -5.0])
    np.testing.assert_allclose(drift.position_at(4.0), [-4.0, 6.0])
    # the raster footprint: read from .npy, scaled, oriented, its source recorded
    cam = sc.footprints["cam"]
    assert isinstance(cam, RasterFootprint) and cam.oriented
    assert cam.source.endswith("cam.npy")
    assert cam.raster_values().max() == pytest.approx(2.0)
    assert cam.evaluate(np.array([1.0]), np.array([0.0]))[0][0] == pytest.approx(2.0)
    assert cam.evaluate(np.array([-1.0]), np.array([0.0]))[0][0] == pytest.approx(0.0)
    # two groups, each with its task map, primary task and law
    surveyors, trackers = sc.agents
    assert surveyors.task_footprints("survey") == {"survey": sc.footprints["wide"]}
    assert trackers.task_footprints("survey") == {
        "track": sc.footprints["cam"],
        "survey": sc.footprints["narrow"],
    }
    assert trackers.primary == "track" and trackers.max_speed == pytest.approx(2.0)
    np.testing.assert_allclose(trackers.headings, [1.5])
    assert isinstance(surveyors.law, GradientLaw)
    assert (surveyors.law.alpha, surveyors.law.alpha_heading) == pytest.approx((2.0, 0.25))
    assert trackers.law is None and isinstance(sc.law, SwitchingLaw)
    # events in time order; the added agent is number 3 (after the file's 0-2)
    first, second = sc.events
    assert first.time == pytest.approx(0.1) and tuple(first.lose) == (0,)
    assert first.add is not None and first.add.name == "reserve"
    np.testing.assert_allclose(first.add.positions, [[1.0, 1.0]])
    assert tuple(first.reassign) == (1, 3) and first.primary == "track"
    assert first.tasks == {"track": sc.footprints["narrow"]}
    assert second.time == pytest.approx(0.3) and tuple(second.lose) == (3,)
    assert len(sc.all_groups()) == 3
    assert sc.random_losses == dfs.RandomLosses(rate=0.01, seed=3, start=1.0)
    # the simulator agrees with that numbering: 0 and 3 end lost, 1 and 2 active
    res = dfs.simulate(sc)
    assert list(res.status[-1]) == [2, 1, 1, 2]  # lost, active, active, lost
    assert np.isnan(res.positions[0, 3, 0]) and not np.isnan(res.positions[2, 3, 0])


def test_lost_agent_numbering_follows_event_time_not_file_order():
    data = _mission()
    late = {"time": 1.5, "add": {"footprint": "sensor", "positions": [[3.0, 3.0]]}}
    early = {"time": 0.5, "add": {"footprint": "sensor", "positions": [[4.0, 4.0], [4, 3]]}}
    # file order: late first; time order numbers early's agents 3-4 and late's agent 5
    data["events"] = [late, early, {"time": 1.0, "lose": [4]}]
    sc = scenario_from_dict(data)
    assert [e.time for e in sc.events] == pytest.approx([0.5, 1.0, 1.5])
    data["events"][2]["lose"] = [5]
    with pytest.raises(
        ScenarioError, match=r"events\[2\]\.lose\[0\]: agent 5 only joins at t = 1.5"
    ):
        scenario_from_dict(data)


# --------------------------------------------------------------------------- bad input
BASE = """\
name = "mission"
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.5

[footprints.sensor]
shape = "gaussian"
sigma = 1.0
radius = 2.0

[footprints.wide]
shape = "disk"
radius = 3.0

[[agents]]
footprint = "sensor"
positions = [[9.0, 4.0], [-7.5, 9.5]]

[[targets]]
footprint = "sensor"
positions = [[0.0, 0.0]]

[controller]
law = "switching"
alpha = 1.0

[simulation]
dt = 0.05
duration = 40.0
"""

TWO_TASKS = """\
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.5
[footprints.sensor]
shape = "gaussian"
sigma = 1.0
[[tasks]]
name = "survey"
[[tasks.targets]]
footprint = "sensor"
positions = [[0.0, 0.0]]
[[tasks]]
name = "track"
[[tasks.targets]]
footprint = "sensor"
positions = [[3.0, 0.0]]
[[agents]]
tasks = { survey = "sensor" }
positions = [[1.0, 1.0]]
"""

ADD_AT_20 = '\n[[events]]\ntime = 20.0\nadd = { footprint = "sensor", positions = [[0.0, 1.0]] }\n'
SENSOR = 'shape = "gaussian"\nsigma = 1.0\nradius = 2.0'
AGENTS = 'footprint = "sensor"\npositions = [[9.0, 4.0], [-7.5, 9.5]]'

# (id, [(old, new), ...] applied to BASE (or TWO_TASKS with "2:" ids), key path, problem)
BAD = [
    ("unknown-key", [(AGENTS, AGENTS + '\ncolour = "red"')], "agents[0].colour", "unknown key"),
    ("unknown-table", [("[simulation]", "[simulaton]")], "simulaton", "unknown key"),
    ("unknown-top-key", [('name = "mission"', 'nmae = "m"')], "nmae", "unknown key"),
    (
        "string-for-number",
        [("spacing = 0.5", 'spacing = "abc"')],
        "domain.spacing",
        "expected a number (got 'abc')",
    ),
    (
        "bool-for-number",
        [("alpha = 1.0", "alpha = true")],
        "controller.alpha",
        "expected a number (got true)",
    ),
    (
        "number-for-string",
        [('footprint = "sensor"\npositions = [[9', "footprint = 3\npositions = [[9")],
        "agents[0].footprint",
        "expected a string (got 3)",
    ),
    (
        "float-for-integer",
        [("duration = 40.0", "duration = 40.0\nrecord_every = 1.5")],
        "simulation.record_every",
        "expected an integer (got 1.5)",
    ),
    (
        "table-for-list",
        [("positions = [[0.0, 0.0]]", "positions = { x = 0.0 }")],
        "targets[0].positions",
        "expected a list",
    ),
    (
        "inf-gain",
        [("alpha = 1.0", "alpha = inf")],
        "controller.alpha",
        "must be a finite number (got inf)",
    ),
    (
        "nan-position",
        [("[[9.0, 4.0], [-7.5, 9.5]]", "[[9.0, 4.0], [nan, 9.5]]")],
        "agents[0].positions[1][0]",
        "must be a finite number (got nan)",
    ),
    (
        "inf-bounds",
        [("[[-10.0, 10.0], [-10.0, 10.0]]", "[[-inf, 10.0], [-10.0, 10.0]]")],
        "domain.bounds[0][0]",
        "must be a finite number (got -inf)",
    ),
    (
        "empty-agents",
        [(AGENTS, ""), ("[[agents]]\n", ""), ('name = "mission"', 'name = "m"\nagents = []')],
        "agents",
        "must not be empty",
    ),
    ("no-agents", [(AGENTS, ""), ("[[agents]]\n", "")], "agents", "missing required key"),
    (
        "empty-positions",
        [("[[9.0, 4.0], [-7.5, 9.5]]", "[]")],
        "agents[0].positions",
        "must not be empty",
    ),
    (
        "negative-sigma",
        [("sigma = 1.0", "sigma = -1.0")],
        "footprints.sensor.sigma",
        "must be > 0 (got -1.0)",
    ),
    (
        "negative-spacing",
        [("spacing = 0.5", "spacing = -0.5")],
        "domain.spacing",
        "must be > 0 (got -0.5)",
    ),
    ("zero-spacing", [("spacing = 0.5", "spacing = 0")], "domain.spacing", "must be > 0 (got 0)"),
    (
        "spacing-larger-than-box",
        [("spacing = 0.5", "spacing = 30.0")],
        "domain.spacing",
        "must not exceed the box size 20",
    ),
    (
        "bounds-reversed",
        [("[[-10.0, 10.0], [-10.0, 10.0]]", "[[10.0, -10.0], [-10.0, 10.0]]")],
        "domain.bounds",
        "xmin must be < xmax",
    ),
    (
        "agent-outside-domain",
        [("[[9.0, 4.0], [-7.5, 9.5]]", "[[9.0, 4.0], [12.0, 0.0]]")],
        "agents[0].positions[1]",
        "outside the domain [[-10.0, 10.0], [-10.0, 10.0]] (got [12.0, 0.0])",
    ),
    (
        "target-outside-domain",
        [("positions = [[0.0, 0.0]]", "positions = [[0.0, -11.0]]")],
        "targets[0].positions[0]",
        "outside the domain",
    ),
    (
        "waypoint-outside-domain",
        [("positions = [[0.0, 0.0]]", "waypoints = [[0.0, 0.0, 0.0], [5.0, 20.0, 0.0]]")],
        "targets[0].waypoints[1]",
        "outside the domain",
    ),
    (
        "waypoint-times-decrease",
        [("positions = [[0.0, 0.0]]", "waypoints = [[5.0, 0.0, 0.0], [1.0, 2.0, 0.0]]")],
        "targets[0].waypoints[1]",
        "times must increase",
    ),
    (
        "waypoint-row-short",
        [("positions = [[0.0, 0.0]]", "waypoints = [[5.0, 0.0]]")],
        "targets[0].waypoints[0]",
        "expected a row [t, x, y] (got [5.0, 0.0])",
    ),
    (
        "point-too-long",
        [("positions = [[0.0, 0.0]]", "positions = [[0.0, 0.0, 1.0]]")],
        "targets[0].positions[0]",
        "expected a point [x, y] (got [0.0, 0.0, 1.0])",
    ),
    (
        "unknown-footprint",
        [('footprint = "sensor"\npositions = [[9', 'footprint = "cam"\npositions = [[9')],
        "agents[0].footprint",
        "unknown footprint 'cam' (known: sensor, wide)",
    ),
    (
        "unknown-target-footprint",
        [('footprint = "sensor"\npositions = [[0.0', 'footprint = "eye"\npositions = [[0.0')],
        "targets[0].footprint",
        "unknown footprint 'eye'",
    ),
    (
        "missing-required",
        [("spacing = 0.5\n", "")],
        "domain.spacing",
        "missing required key",
    ),
    (
        "missing-sigma",
        [(SENSOR, 'shape = "gaussian"\nradius = 2.0')],
        "footprints.sensor.sigma",
        "missing required key",
    ),
    (
        "key-of-other-shape",
        [(SENSOR, SENSOR + "\nedge = 0.1")],
        "footprints.sensor.edge",
        "unknown key for a 'gaussian' footprint",
    ),
    (
        "unknown-shape",
        [(SENSOR, 'shape = "cone"\nsigma = 1.0')],
        "footprints.sensor.shape",
        "must be 'gaussian', 'disk', 'raster' or 'camera' (got 'cone')",
    ),
    (
        "unknown-law",
        [('law = "switching"', 'law = "pid"')],
        "controller.law",
        "must be 'gradient', 'potential', 'switching', 'lloyd', 'assignment' or 'ergodic' "
        "(got 'pid')",
    ),
    (
        "negative-gamma",
        [("alpha = 1.0", "gamma = -0.1")],
        "controller.gamma",
        "must be >= 0 (got -0.1)",
    ),
    (
        "penalty-power-1",
        [("[controller]", "[task]\npenalty_power = 1.0\n[controller]")],
        "task.penalty_power",
        "must be > 1 (got 1.0)",
    ),
    (
        "negative-task-sigma",
        [("[controller]", "[task]\nsigma = -2.0\n[controller]")],
        "task.sigma",
        "must be >= 0 (got -2.0)",
    ),
    (
        "headings-count",
        [(AGENTS, AGENTS + "\nheadings = [0.0, 1.0, 2.0]")],
        "agents[0].headings",
        "expected one number or 2 (one per agent)",
    ),
    (
        "vanish-before-appear",
        [("positions = [[0.0, 0.0]]", "positions = [[0.0, 0.0]]\nappear = 5.0\nvanish = 2.0")],
        "targets[0].vanish",
        "must be > appear",
    ),
    (
        "no-targets-or-regions",
        [('[[targets]]\nfootprint = "sensor"\npositions = [[0.0, 0.0]]\n', "")],
        "targets",
        "at least one",
    ),
    (
        "region-missing-radius",
        [("[controller]", '[[regions]]\nshape = "disk"\ncenter = [0.0, 0.0]\n[controller]')],
        "regions[0].radius",
        "missing required key",
    ),
    (
        "event-after-run",
        [("duration = 40.0", "duration = 40.0\n[[events]]\ntime = 50.0\nlose = [0]")],
        "events[0].time",
        "must lie within the run [0, 40] (got 50.0)",
    ),
    (
        "event-before-run",
        [("duration = 40.0", "duration = 40.0\n[[events]]\ntime = -1.0\nlose = [0]")],
        "events[0].time",
        "must lie within the run",
    ),
    (
        "lose-missing-agent",
        [("duration = 40.0", "duration = 40.0\n[[events]]\ntime = 10.0\nlose = [7]")],
        "events[0].lose[0]",
        "no agent 7 (the mission has 2 agents",
    ),
    (
        "lose-before-join",
        [("duration = 40.0", "duration = 40.0" + ADD_AT_20 + "[[events]]\ntime = 10\nlose = [2]")],
        "events[1].lose[0]",
        "agent 2 only joins at t = 20",
    ),
    (
        "lose-twice",
        [("duration = 40.0", "duration = 40.0\n[[events]]\ntime = 1.0\nlose = [1, 1]")],
        "events[0].lose[1]",
        "agent 1 is already lost",
    ),
    (
        "negative-lose-index",
        [("duration = 40.0", "duration = 40.0\n[[events]]\ntime = 1.0\nlose = [-1]")],
        "events[0].lose[0]",
        "must be >= 0 (got -1)",
    ),
    (
        "reassign-unknown-task",
        [
            (
                "duration = 40.0",
                "duration = 40.0\n[[events]]\ntime = 1.0\n"
                'reassign = { agents = [0], tasks = { hunt = "wide" } }',
            )
        ],
        "events[0].reassign.tasks.hunt",
        "unknown task 'hunt' (known: task)",
    ),
    (
        "negative-loss-rate",
        [("[simulation]", "[losses]\nrate = -0.1\n[simulation]")],
        "losses.rate",
        "must be >= 0 (got -0.1)",
    ),
    ("2:task-not-served", [], "tasks[1]", "no agent group serves task 'track'"),
    (
        "2:mixed-forms",
        [("[[agents]]", '[[targets]]\nfootprint = "sensor"\npositions = [[0.0, 0.0]]\n[[agents]]')],
        "targets",
        "cannot be combined with [[tasks]]",
    ),
    (
        "2:duplicate-task",
        [('name = "track"', 'name = "survey"')],
        "tasks[1].name",
        "duplicate task name 'survey'",
    ),
    (
        "2:footprint-with-two-tasks",
        [('tasks = { survey = "sensor" }', 'footprint = "sensor"')],
        "agents[0].footprint",
        "this file has 2 tasks",
    ),
    (
        "2:unknown-task",
        [('tasks = { survey = "sensor" }', 'tasks = { survey = "sensor", hunt = "sensor" }')],
        "agents[0].tasks.hunt",
        "unknown task 'hunt' (known: survey, track)",
    ),
    (
        "grid-too-fine",  # 2e10 × 2e10 cells: refused before anything is allocated
        [("spacing = 0.5", "spacing = 1e-9")],
        "domain.spacing",
        "too fine",
    ),
    (
        "too-many-steps",
        [("dt = 0.05", "dt = 1e-9")],
        "simulation.dt",
        "steps (at most",
    ),
    (
        "2:primary-not-served",
        [('tasks = { survey = "sensor" }', 'tasks = { survey = "sensor" }\nprimary = "track"')],
        "agents[0].primary",
        "'track' is not one of this group's tasks (survey)",
    ),
]


def _write(tmp_path, monkeypatch, case_id: str, edits) -> str:
    text = TWO_TASKS if case_id.startswith("2:") else BASE
    for old, new in edits:
        assert old in text, f"test edit does not apply: {old!r}"
        text = text.replace(old, new, 1)
    (tmp_path / "mission.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    return "mission.toml"


def _refused(source, key: str, problem: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(source)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{source}: {key}: "), msg
    assert problem in msg, msg
    assert isinstance(info.value, ValueError)
    return info.value


@pytest.mark.parametrize(("case_id", "edits", "key", "problem"), BAD, ids=[c[0] for c in BAD])
def test_bad_input_is_refused_with_one_line(tmp_path, monkeypatch, case_id, edits, key, problem):
    source = _write(tmp_path, monkeypatch, case_id, edits)
    err = _refused(source, key, problem)
    assert (err.file, err.key) == (source, key)


def test_base_files_of_the_bad_cases_are_valid(tmp_path, monkeypatch):
    # so each refusal above is caused by its edit alone
    assert load_scenario(_write(tmp_path, monkeypatch, "base", [])).n_agents == 2
    served = [('tasks = { survey = "sensor" }', 'tasks = { survey = "sensor", track = "sensor" }')]
    assert load_scenario(_write(tmp_path, monkeypatch, "2:ok", served)).task_names == [
        "survey",
        "track",
    ]


def test_task_served_only_by_a_reassignment_is_accepted(tmp_path, monkeypatch):
    event = '\n[[events]]\ntime = 5.0\nreassign = { agents = [0], tasks = { track = "sensor" } }\n'
    sc = load_scenario(
        _write(tmp_path, monkeypatch, "2:ok", [("[[agents]]", event + "[[agents]]")])
    )
    assert tuple(sc.events[0].reassign) == (0,)


def test_toml_syntax_error_names_line_and_column(tmp_path, monkeypatch):
    source = _write(tmp_path, monkeypatch, "syntax", [("spacing = 0.5", "spacing = = 0.5")])
    with pytest.raises(ScenarioError) as info:
        load_scenario(source)
    msg = str(info.value)
    assert msg.startswith("mission.toml: line 4, column ") and "invalid TOML (" in msg
    assert "\n" not in msg


def test_missing_file_names_it_and_lists_bundled(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "nowhere.toml")
    msg = str(info.value)
    assert "no such scenario file or bundled scenario" in msg
    assert "nowhere.toml" in msg and "example" in msg and "\n" not in msg
    with pytest.raises(ScenarioError, match="'no-such-name'"):
        load_scenario("no-such-name")
    with pytest.raises(ScenarioError, match="no-such-name"):
        bundled_path("no-such-name")


def test_top_level_not_a_table():
    with pytest.raises(ScenarioError, match=r"^<dict>: expected a table"):
        scenario_from_dict([1, 2])  # type: ignore[arg-type]


# --------------------------------------------------------------------------- raster files
def _raster_case(tmp_path, monkeypatch, file_name: str) -> str:
    cam = f'\n[footprints.cam]\nshape = "raster"\nfile = "{file_name}"\ncell = 0.5\n'
    return _write(tmp_path, monkeypatch, "raster", [("[[agents]]", cam + "\n[[agents]]")])


def test_rgb_png_footprint_is_refused(tmp_path, monkeypatch):
    from PIL import Image

    Image.new("RGB", (3, 3), (255, 0, 0)).save(tmp_path / "cam.png")
    source = _raster_case(tmp_path, monkeypatch, "cam.png")
    _refused(source, "footprints.cam.file", "must be a greyscale image (its mode is RGB)")


def test_unreadable_png_footprint_is_refused(tmp_path, monkeypatch):
    (tmp_path / "cam.png").write_bytes(b"this is not a picture")
    source = _raster_case(tmp_path, monkeypatch, "cam.png")
    err = _refused(source, "footprints.cam.file", "cannot read raster")
    assert "cam.png" in str(err)


def test_missing_raster_file_is_refused(tmp_path, monkeypatch):
    source = _raster_case(tmp_path, monkeypatch, "gone.npy")
    _refused(source, "footprints.cam.file", "file not found")


def test_npy_not_2d_is_refused(tmp_path, monkeypatch):
    np.save(tmp_path / "cam.npy", np.ones((2, 2, 2)))
    source = _raster_case(tmp_path, monkeypatch, "cam.npy")
    _refused(source, "footprints.cam.file", "must be 2-D")


def test_negative_raster_values_are_refused(tmp_path, monkeypatch):
    np.save(tmp_path / "cam.npy", -np.ones((3, 3)))
    source = _raster_case(tmp_path, monkeypatch, "cam.npy")
    _refused(source, "footprints.cam.file", ">= 0")


def test_raster_region_and_sigma_image_are_read_relative_to_the_file(tmp_path, monkeypatch):
    from PIL import Image

    sub = tmp_path / "maps"
    sub.mkdir()
    Image.new("L", (4, 4), 255).save(sub / "need.png")
    Image.new("RGB", (4, 4)).save(sub / "colour.png")
    region = '[[regions]]\nshape = "raster"\nfile = "maps/need.png"\nlevel = 0.5\n'
    source = _write(tmp_path, monkeypatch, "region", [("[controller]", region + "[controller]")])
    monkeypatch.chdir(sub)  # relative names are read next to the file, not in the cwd
    sc = load_scenario(tmp_path / source)
    (rr,) = sc.tasks[0].regions
    assert isinstance(rr, RasterRegion)
    assert rr.values(sc.grid).max() == pytest.approx(0.5)
    bad_sigma = [("[controller]", '[task]\nsigma = "maps/colour.png"\n[controller]')]
    source = _write(tmp_path, monkeypatch, "sigma", bad_sigma)
    _refused(source, "task.sigma", "greyscale")


# --------------------------------------------------------------------------- key paths
@pytest.mark.parametrize(
    ("loc", "text"),
    [
        (("agents", 0, "positions", 1), "agents[0].positions[1]"),
        (("footprints", "sensor", "sigma"), "footprints.sensor.sigma"),
        (("footprints", "my cam"), 'footprints."my cam"'),
        ((), ""),
    ],
)
def test_key_path(loc, text):
    assert key_path(loc) == text
