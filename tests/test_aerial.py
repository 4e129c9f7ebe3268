"""Aerial swarms (issue 22): altitude-dependent DFs, agents that choose their altitude, the
vertical limits, and the refusals of bad input."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from dfswarm.apps.cli import main
from dfswarm.core.altitude import CameraFootprint, Quality, ScaledFootprint
from dfswarm.core.footprints import DiskFootprint, GaussianFootprint, RasterFootprint
from dfswarm.mission.load import scenario_from_dict
from dfswarm.sim.simulate import simulate
from dfswarm.sim.simulator import Simulator

HEAD = """\
name = "aerial"
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.1
"""


def scenario_from_toml(text: str):
    return scenario_from_dict(tomllib.loads(text))


def _mission(footprint: str, agents: str, demand: str, law: str = "gradient", extra: str = ""):
    return f"""{HEAD}
[footprints.cam]
{footprint}
{demand}
[[agents]]
footprint = "cam"
{agents}
[controller]
law = "{law}"
{extra}
[simulation]
dt = 0.05
duration = 1.0
"""


DISK_DEMAND = """[footprints.area]
shape = "disk"
radius = 1.5
[[targets]]
footprint = "area"
positions = [[0.0, 0.0]]
"""
LIMITS = """[agents.vehicle]
min_altitude = 0.2
max_altitude = 5.0
"""

CAMERAS = {
    "camera-round": 'shape = "camera"\nfov_deg = 70.0',
    "camera-square": 'shape = "camera"\nfov_deg = 50.0\nview = "square"',
    "camera-table": 'shape = "camera"\nfov_deg = 60.0\nquality_table = [[0.5, 3.0], [2.0, 0.6],'
    " [4.0, 0.2]]",
    "gaussian-scaled": 'shape = "gaussian"\nsigma = 0.5\nscale_with_altitude = true',
    "disk-scaled": 'shape = "disk"\nradius = 0.7\nscale_with_altitude = true\nref_altitude = 1.2',
}


def _cost_at(sim: Simulator, state, z: np.ndarray) -> float:
    return sim.evaluate(state.replace(altitudes=np.asarray(z, float))).cost


@pytest.mark.parametrize("kind", sorted(CAMERAS))
def test_altitude_descent_is_minus_the_finite_difference_of_J(kind):
    agents = "positions = [[0.23, -0.31], [-0.52, 0.44]]\naltitudes = [1.13, 0.91]\n" + LIMITS
    sim = Simulator(scenario_from_toml(_mission(CAMERAS[kind], agents, DISK_DEMAND)))
    state = sim.reset()
    z = np.array(state.altitudes)
    ev = sim.evaluate(state)
    assert np.abs(ev.climb).max() > 1e-3  # the check below is not 0 = 0
    h = 1e-5
    for a in range(2):
        dz = np.zeros(2)
        dz[a] = h
        fd = -(_cost_at(sim, state, z + dz) - _cost_at(sim, state, z - dz)) / (2 * h)
        descent = sim.evaluate(state.replace(altitudes=z)).climb[a]  # gain α = 1
        assert descent == pytest.approx(fd, rel=1e-4, abs=1e-7), (kind, a)


@pytest.mark.parametrize(
    "fp",
    [
        CameraFootprint(fov_deg=80.0, edge=0.2),
        CameraFootprint(fov_deg=40.0, view="square", edge=0.1, quality=Quality("constant")),
        ScaledFootprint(GaussianFootprint(sigma=0.6), 1.0, Quality()),
        ScaledFootprint(DiskFootprint(radius=0.8, edge=0.15), 0.7, Quality()),
        ScaledFootprint(
            RasterFootprint(np.outer([0, 1, 2, 1, 0], [1, 2, 1.0]), 0.3, True), 1.0, Quality()
        ),
    ],
    ids=["round", "square", "gaussian", "disk", "raster"],
)
def test_dD_dz_is_the_finite_difference_of_D(fp):
    rng = np.random.default_rng(3)
    ox, oy = rng.uniform(-1.5, 1.5, (2, 400))
    z, h = 1.37, 1e-6
    v, _dx, _dy, _dth, dz = fp.evaluate_z(ox, oy, z, heading=0.4)
    up = fp.evaluate_z(ox, oy, z + h, heading=0.4)[0]
    down = fp.evaluate_z(ox, oy, z - h, heading=0.4)[0]
    smooth = np.abs(up - 2 * v + down) < 1e-9  # away from a ramp's kinks
    assert smooth.mean() > 0.8 and np.abs(dz[smooth]).max() > 0
    np.testing.assert_allclose(dz[smooth], ((up - down) / (2 * h))[smooth], rtol=1e-5, atol=1e-6)


def test_camera_ground_radius_and_quality():
    cam = CameraFootprint(fov_deg=90.0, ref_altitude=2.0, amplitude=3.0)
    member = cam.at(4.0)
    assert isinstance(member, DiskFootprint)
    assert member.radius == pytest.approx(4.0)  # z · tan(45°)
    assert member.amplitude == pytest.approx(3.0 * (2.0 / 4.0) ** 2)  # inverse square


def _dense_J(z: float, fov: float, rho: float, dx: float) -> float:
    """J(z) of one round camera at the origin over a uniform disk of radius ρ, plain NumPy."""
    c = np.arange(-3.0 + dx / 2, 3.0, dx)
    X, Y = np.meshgrid(c, c, indexing="ij")
    d = np.hypot(X, Y)
    demand = np.clip((rho - d) / dx + 0.5, 0.0, 1.0)
    r = z * math.tan(math.radians(fov) / 2)
    ramp = 3 * dx  # the camera's default edge ramp: three cells
    cover = (1.0 / z) ** 2 * np.clip((r - d) / ramp + 0.5, 0.0, 1.0)
    return float(np.sum(np.maximum(demand - cover, 0.0) ** 2) * dx * dx)


def test_one_camera_settles_at_the_altitude_that_minimises_J():
    fov, rho, dx = 90.0, 1.5, 0.1
    agents = "positions = [[0.0, 0.0]]\naltitudes = 0.8\n" + LIMITS
    text = _mission(f'shape = "camera"\nfov_deg = {fov}', agents, DISK_DEMAND)
    text = text.replace("duration = 1.0", "duration = 30.0")
    res = simulate(scenario_from_toml(text))
    zs = np.arange(0.3, 4.0, 1e-3)
    best = zs[np.argmin([_dense_J(z, fov, rho, dx) for z in zs])]
    t = math.tan(math.radians(fov) / 2)
    z_end = res.altitudes[-1, 0]
    assert res.altitudes[0, 0] == 0.8 and abs(z_end - 0.8) > 0.5  # it moved
    print(f"z_end {z_end:.4f}, dense argmin {best:.4f}")
    assert abs(z_end * t - best * t) <= dx  # within one grid cell of footprint radius


def test_two_square_cameras_meet_without_gap_or_overlap():
    demand = """[[regions]]
shape = "polygon"
vertices = [[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]
"""
    cam = 'shape = "camera"\nfov_deg = 90.0\nview = "square"'
    agents = "positions = [[-0.4, 0.15], [0.5, -0.1]]\naltitudes = [0.5, 0.6]\n" + LIMITS
    text = _mission(cam, agents, demand).replace("duration = 1.0", "duration = 40.0")
    res = simulate(scenario_from_toml(text))
    (x1, y1), (x2, y2) = res.positions[-1]
    h1, h2 = res.altitudes[-1]  # half sides: z · tan(45°)
    margin = 0.25  # two and a half grid cells
    print(f"x {x1:.3f} {x2:.3f}, y {y1:.3f} {y2:.3f}, half sides {h1:.3f} {h2:.3f}")
    assert abs(abs(x2 - x1) - (h1 + h2)) <= margin  # neither a gap nor an overlap
    assert abs(h1 - 1.0) <= margin and abs(h2 - 1.0) <= margin
    assert res.cost[-1] < 0.1 * res.cost[0]


@pytest.mark.parametrize("law", ["gradient", "switching", "potential", "lloyd"])
def test_vertical_limits_hold_at_every_recorded_step(law):
    agents = """positions = [[0.3, 0.2], [-1.0, 0.5]]
altitudes = [0.5, 2.9]
[agents.vehicle]
min_altitude = 0.4
max_altitude = 3.0
max_climb_rate = 0.3
"""
    text = _mission('shape = "camera"\nfov_deg = 90.0', agents, DISK_DEMAND, law=law)
    res = simulate(scenario_from_toml(text.replace("duration = 1.0", "duration = 6.0")))
    z = res.altitudes
    assert z.shape == res.positions.shape[:2]
    assert (z >= 0.4).all() and (z <= 3.0).all()
    rate = np.abs(np.diff(z, axis=0)) / np.diff(res.time)[:, None]
    assert rate.max() <= 0.3 * (1 + 1e-9)
    if law == "lloyd":  # the baselines hold their altitude
        assert (z == z[0]).all()
    else:
        assert rate.max() == pytest.approx(0.3)  # the limit was reached, and held


def test_altitudes_are_saved_in_the_trajectory(tmp_path):
    import xarray as xr

    agents = "positions = [[0.0, 0.0]]\naltitudes = 1.0\n" + LIMITS
    res = simulate(scenario_from_toml(_mission('shape = "camera"\nfov_deg = 60.0', agents,
                                               DISK_DEMAND)))  # fmt: skip
    out = res.save(tmp_path / "run", figure=False)
    with xr.open_dataset(out / "trajectory.nc") as ds:
        np.testing.assert_array_equal(ds["altitudes"].values, res.altitudes)
        assert "take-off" in ds["altitudes"].attrs["comment"]


BAD = [
    ('shape = "camera"\nfov_deg = 180.0', LIMITS, "fov_deg"),
    ('shape = "camera"\nfov_deg = 60.0',
     "[agents.vehicle]\nmin_altitude = 3.0\nmax_altitude = 2.0\n", "must not exceed"),
    ('shape = "camera"\nfov_deg = 60.0', LIMITS.replace("5.0", "0.9"), "outside"),
    ('shape = "camera"\nfov_deg = 60.0', "", "min_altitude"),
]  # fmt: skip


@pytest.mark.parametrize("fp,limits,needle", BAD, ids=["fov", "min>max", "outside", "no-min"])
def test_bad_aerial_input_is_one_line_and_exit_2(tmp_path, fp, limits, needle):
    agents = "positions = [[0.0, 0.0]]\naltitudes = 1.0\n" + limits
    path = tmp_path / "m.toml"
    path.write_text(_mission(fp, agents, DISK_DEMAND))
    res = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "m.toml" in lines[0], lines


def test_a_camera_without_altitudes_is_refused():
    with pytest.raises(ValueError, match="altitudes"):
        scenario_from_toml(_mission('shape = "camera"\nfov_deg = 60.0',
                                    "positions = [[0.0, 0.0]]", DISK_DEMAND))  # fmt: skip


def test_exports_carry_each_agent_altitude_above_take_off(tmp_path):
    pytest.importorskip("pyproj")
    pytest.importorskip("shapely")
    from dfswarm.output.export import export_run

    text = """name = "aerial-map"
[domain]
origin = [48.2, 16.36]
bounds = [[-30.0, 30.0], [-30.0, 30.0]]
spacing = 1.0
[footprints.cam]
shape = "camera"
fov_deg = 60.0
ref_altitude = 10.0
[[regions]]
shape = "disk"
center = [5.0, 0.0]
radius = 12.0
[[agents]]
footprint = "cam"
positions = [[-10.0, 0.0], [0.0, 10.0]]
altitudes = [8.0, 20.0]
[agents.vehicle]
min_altitude = 2.0
max_altitude = 40.0
max_climb_rate = 1.0
[agents.export]
tolerance = 0.5
[controller]
law = "gradient"
alpha = 0.2
[simulation]
dt = 0.1
duration = 8.0
"""
    res = simulate(scenario_from_toml(text))
    assert np.ptp(res.altitudes[:, 0]) > 2.0  # the altitude changed along the way
    run = res.save(tmp_path / "run", figure=False)
    out, _ = export_run(run, ["geojson", "qgc", "wpl"])
    tracks = json.loads((out / "tracks.geojson").read_text())["features"]
    for a in range(2):
        feat = next(f for f in tracks if f["properties"].get("agent") == a)
        z = np.array(feat["geometry"]["coordinates"])[:, 2]
        np.testing.assert_allclose(z, res.altitudes[:, a])
        assert "above take-off" in feat["properties"]["altitude"]
    plan = json.loads((out / "plans" / "agent_0.plan").read_text())
    items = plan["mission"]["items"]
    flown = [it for it in items if it.get("command") in (22, 16)]  # take-off, waypoints
    alts = [it["params"][6] for it in flown]
    assert "above take-off" in plan["dfswarm"]["altitude"]
    assert alts[0] == pytest.approx(res.altitudes[0, 0])  # the plan climbs as the run did
    assert alts[-1] == pytest.approx(res.altitudes[-1, 0]) and alts[-1] - alts[0] > 2.0
    assert all(it.get("frame") == 3 for it in flown)  # MAV_FRAME_GLOBAL_RELATIVE_ALT
    wpl = next((out / "wpl").glob("agent_0.*")).read_text().splitlines()
    z_wpl = [float(r.split("\t")[10]) for r in wpl[2:] if r.split("\t")[3] in ("22", "16")]
    np.testing.assert_allclose(z_wpl, alts, atol=1e-6)  # the same waypoints, same altitudes


@pytest.mark.parametrize("kind", ["camera-round", "camera-square", "disk-scaled"])
def test_the_compiled_altitude_descent_is_the_numpy_one(kind):
    from dfswarm.sim.altitude import _window_dz

    agents = (
        "positions = [[0.23, -0.31], [-0.52, 0.44], [2.9, 2.9]]\naltitudes = [1.13, 0.91, 1.6]\n"
    )
    sim = Simulator(scenario_from_toml(_mission(CAMERAS[kind], agents + LIMITS, DISK_DEMAND)))
    state = sim.reset()
    ev = sim.evaluate(state)
    fs, h = ev.fields, 0.1
    for a, s in enumerate(sim._slots):
        z = float(state.altitudes[a])
        numpy = _window_dz(fs, s.footprint, s.footprint.member(z, h), a, z, fs.descent_weight(0))
        assert ev.climb[a] == pytest.approx(numpy, rel=1e-9, abs=1e-12)


def test_scenario_cost_takes_the_altitudes():
    agents = "positions = [[0.2, 0.1], [-0.5, 0.4]]\naltitudes = [1.1, 0.8]\n" + LIMITS
    sc = scenario_from_toml(_mission(CAMERAS["camera-round"], agents, DISK_DEMAND))
    sim = Simulator(sc)
    state = sim.reset()
    assert sc.cost(sc.initial_positions) == sim.evaluate(state).cost
    higher = sc.cost(sc.initial_positions, altitudes=[1.5, 0.8])
    assert higher == _cost_at(sim, state, [1.5, 0.8]) and higher != sim.evaluate(state).cost
