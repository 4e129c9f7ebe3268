"""Terrain under an aerial mission (``[domain] terrain``, issue 22): the agents follow the
ground, so their altitude is the height their sensor sees and what the vertical limits bound;
the recording and the exports carry the ground's elevation (plans in MAVLink's terrain frame,
read back by pymavlink; tracks and bags at ground + height, read back by rosbags)."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner

from dfswarm.apps.cli import main
from dfswarm.core.grid import Grid
from dfswarm.mission.dump import scenario_files
from dfswarm.mission.load import data_files, load_scenario, scenario_from_dict
from dfswarm.output.io import load_trajectory
from dfswarm.sim.simulate import simulate
from dfswarm.sim.terrain import Terrain

MISSION = """name = "hills"
[domain]
bounds = [[-6.0, 6.0], [-4.0, 4.0]]
spacing = 0.2
{domain}
[footprints.cam]
shape = "camera"
fov_deg = 60.0
ref_altitude = 2.0
[[regions]]
shape = "disk"
center = [2.0, 0.0]
radius = 1.5
[[agents]]
footprint = "cam"
positions = [[-3.0, -1.0], [-3.0, 1.5]]
{altitudes}
max_speed = 1.0
[agents.vehicle]
min_altitude = 0.5
max_altitude = 8.0
max_climb_rate = 0.5
[controller]
law = "switching"
neighborhood = 3.0
alpha = 2.0
[simulation]
dt = 0.1
duration = 3.0
"""
AGENTS = "altitudes = [2.5, 3.0]"


def hills(nx: int = 60, ny: int = 40) -> np.ndarray:
    """An image (ny, nx), row 0 at the top: a hill east of the centre on a slope."""
    y = np.linspace(4.0, -4.0, ny)[:, None] * (1 - 1 / ny)  # cell centres, top row first
    x = np.linspace(-6.0, 6.0, nx)[None, :] * (1 - 1 / nx)
    return 3.0 * np.exp(-((x - 2.0) ** 2 + y**2) / 8.0) + 0.2 * x + 0.1 * y


def write(tmp_path, domain: str = 'terrain = "dem.npy"', altitudes: str = AGENTS, dem=None):
    np.save(tmp_path / "dem.npy", hills() if dem is None else dem)
    path = tmp_path / "m.toml"
    path.write_text(MISSION.format(domain=domain, altitudes=altitudes), encoding="utf-8")
    return path


def test_terrain_is_bilinear_between_cell_centres_and_held_beyond_them():
    grid = Grid(((0.0, 4.0), (0.0, 2.0)), 1.0)
    xs, ys = grid.mesh()
    plane = 1.0 + 0.5 * xs - 2.0 * ys
    t = Terrain(grid, plane)
    inside = np.array([[0.5, 0.5], [1.7, 1.2], [3.5, 1.5], [2.25, 0.9]])
    np.testing.assert_allclose(t.at(inside), 1.0 + 0.5 * inside[:, 0] - 2.0 * inside[:, 1])
    # beyond the outer cell centres: the nearest edge value (clamped), NaN stays NaN
    np.testing.assert_allclose(t.at(np.array([[0.0, 0.0], [4.0, 2.0]])), [0.25, -0.25])
    assert np.isnan(t.at(np.array([[np.nan, 1.0]]))).all()
    # an image's row 0 is the top (largest y): from_image and image() are inverse
    img = np.arange(8.0).reshape(2, 4)
    t2 = Terrain.from_image(grid, img)
    assert t2.at(np.array([[0.5, 1.5]]))[0] == img[0, 0]  # top-left cell
    assert t2.at(np.array([[3.5, 0.5]]))[0] == img[1, 3]  # bottom-right cell
    np.testing.assert_array_equal(t2.image(), img)
    with pytest.raises(ValueError, match="4 x 2 grid"):
        Terrain(grid, np.zeros((2, 4)))


def test_the_sensor_sees_its_height_above_the_ground_and_the_run_records_the_ground(tmp_path):
    """Over terrain the agents move exactly as over flat ground (their altitude is their height
    above it); ``ground_elevation`` is the terrain under each agent, the summary's vertical
    speed is that of ground + height, and the vertical limits hold above the ground."""
    over = load_scenario(write(tmp_path))
    flat = scenario_from_dict(tomllib.loads(MISSION.format(domain="", altitudes=AGENTS)))
    a, b = simulate(over), simulate(flat)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.altitudes, b.altitudes)
    assert a.altitudes.min() >= 0.5 - 1e-12 and a.altitudes.max() <= 8.0 + 1e-12
    run = a.save(tmp_path / "run", figure=False)
    ds = load_trajectory(run / "trajectory.nc")
    ground = ds["ground_elevation"].values
    # the image's top-left cell is the grid's (x min, y max) corner
    img = hills()
    assert over.terrain.at(np.array([[-5.9, 3.9]]))[0] == pytest.approx(img[0, 0])
    np.testing.assert_allclose(ground, over.terrain.at(a.positions))
    assert np.ptp(ground[:, 0]) > 0.05  # the agent crossed the slope
    summary = json.loads((run / "summary.json").read_text())
    climb = np.diff(a.altitudes + ground, axis=0) / np.diff(a.time)[:, None]
    assert summary["terrain"]["max_vertical_speed_m_s"] == pytest.approx(np.abs(climb).max())
    assert summary["terrain"]["elevation_max"] == pytest.approx(img.max())
    assert "ground_elevation" not in load_trajectory(b.save(tmp_path / "flat", figure=False))


def test_a_terrain_mission_round_trips_through_its_file(tmp_path):
    path = write(tmp_path)
    assert data_files(tomllib.loads(path.read_text())) == ["dem.npy"]  # what `show --out` copies
    sc = load_scenario(path)
    out = tmp_path / "dump"
    out.mkdir()
    files = scenario_files(sc, "again")
    assert 'terrain = "again.terrain-ground.npy"' in files["again.toml"].decode()
    for name, content in files.items():
        (out / name).write_bytes(content)
    back = load_scenario(out / "again.toml")
    np.testing.assert_array_equal(back.terrain.elevation, sc.terrain.elevation)


BAD = [
    ('terrain = "small.npy"', AGENTS, "is 10 x 60; the grid needs 40 x 60"),
    ('terrain = "dem.npy"', "", "only a mission whose agents have altitudes"),
    ('terrain = "dem.png"', AGENTS, "must be a .npy"),
    ('terrain = "dem.tif"', AGENTS, "needs a mission on a map"),
    ('terrain = "nan.npy"', AGENTS, "not finite"),
    ('terrain = "none.npy"', AGENTS, "file not found"),
]


@pytest.mark.parametrize(("domain", "altitudes", "message"), BAD, ids=[b[2][:20] for b in BAD])
def test_a_bad_terrain_is_one_line_naming_the_key_and_exit_2(tmp_path, domain, altitudes, message):
    write(tmp_path, domain, altitudes)
    np.save(tmp_path / "small.npy", hills()[:10])
    bad = hills()
    bad[3, 4] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    for name in ("dem.png", "dem.tif"):
        (tmp_path / name).write_bytes(b"x")
    if not altitudes:  # a planar group cannot keep the camera: give it a disk
        text = (tmp_path / "m.toml").read_text().replace('footprint = "cam"\n', 'footprint = "d"\n')
        text = text.replace("[agents.vehicle]\nmin_altitude = 0.5\nmax_altitude = 8.0\n"
                            "max_climb_rate = 0.5\n", "")  # fmt: skip
        text += '[footprints.d]\nshape = "disk"\nradius = 1.0\n'
        (tmp_path / "m.toml").write_text(text)
    res = CliRunner().invoke(main, ["validate", str(tmp_path / "m.toml")])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "domain.terrain" in line and message in line, line


def test_a_geotiff_terrain_on_a_map_and_the_exports_above_it(tmp_path):
    """A DEM in WGS 84 under a local-tangent-plane mission: reprojected by rasterio onto the
    grid; the plans fly the run's heights in MAV_FRAME_GLOBAL_TERRAIN_ALT (pymavlink reads
    them), QGroundControl's terrain-frame mode; the tracks and the bag at ground + height."""
    rasterio = pytest.importorskip("rasterio")
    pyproj = pytest.importorskip("pyproj")
    pytest.importorskip("shapely")
    from affine import Affine
    from pymavlink import mavutil, mavwp
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from dfswarm.output.export import export_run

    lat0, lon0 = 43.72, 10.40

    def dem(lon, lat):  # metres: a slope of about 1 in 30 to the east plus a ridge
        return 20.0 + 3.6e3 * (lon - lon0) + 2.0 * np.cos(2e3 * (lat - lat0))

    step = 2e-6  # degrees (≈ 0.16 m east, 0.22 m north): finer than the mission's grid
    lons = lon0 - 1e-3 + step * (np.arange(1000) + 0.5)
    lats = lat0 + 1e-3 - step * (np.arange(1000) + 0.5)
    west_north = Affine(step, 0.0, lon0 - 1e-3, 0.0, -step, lat0 + 1e-3)
    profile = {"driver": "GTiff", "width": 1000, "height": 1000, "count": 1, "dtype": "float64"}
    with rasterio.open(tmp_path / "dem.tif", "w", crs="EPSG:4326", transform=west_north,
                       **profile) as f:  # fmt: skip
        f.write(dem(lons[None, :], lats[:, None]), 1)
    domain = f'origin = [{lat0}, {lon0}]\nterrain = "dem.tif"'
    path = write(tmp_path, domain)
    text = path.read_text().replace("[controller]", "[agents.export]\ntolerance = 0.05\n\n"
                                    "[controller]")  # fmt: skip
    path.write_text(text)
    sc = load_scenario(path)
    to_lonlat = pyproj.Transformer.from_crs(
        pyproj.CRS.from_wkt(sc.geo["crs_wkt"]), "EPSG:4326", always_xy=True
    )
    xs, ys = sc.grid.mesh()
    lon, lat = to_lonlat.transform(xs, ys)
    np.testing.assert_allclose(sc.terrain.elevation, dem(lon, lat), atol=2e-3)
    res = simulate(sc)
    run = res.save(tmp_path / "run", figure=False)
    out, _ = export_run(run, ["geojson", "qgc", "wpl", "ros2bag"])
    ground = load_trajectory(run / "trajectory.nc")["ground_elevation"].values
    # WPL: pymavlink loads it; the waypoints are in the terrain frame at the run's heights
    path0 = next((out / "wpl").glob("agent_0.*"))
    wp = mavwp.MAVWPLoader()
    items = [wp.wp(i) for i in range(wp.load(str(path0)))]
    flown = [it for it in items[1:] if it.command in (16, 22)]
    assert {it.frame for it in flown} == {mavutil.mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT}
    assert flown[0].z == pytest.approx(res.altitudes[0, 0], abs=1e-6)
    assert flown[-1].z == pytest.approx(res.altitudes[-1, 0], abs=1e-6)
    plan = json.loads((out / "plans" / "agent_0.plan").read_text())
    assert plan["mission"]["globalPlanAltitudeMode"] == 4  # QGC's AltitudeModeTerrainFrame
    assert {it["frame"] for it in plan["mission"]["items"] if it["command"] in (16, 22)} == {10}
    assert "above the terrain" in plan["dfswarm"]["altitude"]
    tracks = json.loads((out / "tracks.geojson").read_text())["features"]
    feat = next(f for f in tracks if f["properties"].get("agent") == 0)
    z = np.array(feat["geometry"]["coordinates"])[:, 2]
    np.testing.assert_allclose(z, ground[:, 0] + res.altitudes[:, 0])
    with AnyReader([out / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        odom = [c for c in r.connections if c.topic.endswith("agent_1/odom")]
        got = [r.deserialize(raw, c.msgtype).pose.pose.position.z
               for c, _, raw in r.messages(connections=odom)]  # fmt: skip
    np.testing.assert_allclose(got, ground[:, 1] + res.altitudes[:, 1], atol=1e-9)
