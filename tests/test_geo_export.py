"""A held-out georeferenced mission, run and exported, checked with readers this project did not
write: a mission in UTM zone 33N (Vienna), its demand GeoTIFF in WGS 84, its zones and targets
in ETRS89-LAEA (EPSG:3035). rasterio reads the GeoTIFFs, pymavlink the WPL files, rosbags the
bag, shapely and pyproj check where the tracks are."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rasterio")
pytest.importorskip("pyogrio")
pytest.importorskip("rosbags")
pytest.importorskip("pymavlink")

import pyproj
import rasterio
import shapely
from affine import Affine

import dfswarm as dfs
from dfswarm.output.export import FORMATS, ExportError, export_run
from dfswarm.output.io import load_trajectory

UTM = "EPSG:32633"
LAEA = "EPSG:3035"
X0, Y0 = 601_000.0, 5_340_000.0  # the domain's lower-left corner (UTM 33N, near Vienna)
SIZE = 1000.0
START = [
    [16.360752, 48.206074],
    [16.36129, 48.206067],
    [16.361828, 48.206061],
    [16.362366, 48.206054],
]  # lon, lat
TARGETS_UTM = [(601_350.0, 5_340_600.0), (601_700.0, 5_340_450.0)]
ZONE_UTM = [(601_420.0, 5_340_250.0), (601_560.0, 5_340_250.0), (601_560.0, 5_340_360.0),
            (601_420.0, 5_340_360.0)]  # fmt: skip
TOLERANCE = 2.0


def _to(src: str, dst: str):
    return pyproj.Transformer.from_crs(src, dst, always_xy=True)


def _write_world(folder: Path) -> None:
    """The map files: a WGS 84 GeoTIFF (a smooth crowd) and a GeoPackage in EPSG:3035."""
    lon0, lat0 = _to(UTM, "EPSG:4326").transform(X0 - 200, Y0 + SIZE + 200)
    px, w, h = 0.0002, 120, 80
    lon = lon0 + px * (np.arange(w) + 0.5)
    lat = lat0 - px * (np.arange(h) + 0.5)
    cx, cy = _to(UTM, "EPSG:4326").transform(601_500.0, 5_340_700.0)
    LON, LAT = np.meshgrid(lon, lat)
    crowd = 0.3 * np.exp(-(((LON - cx) / 0.0006) ** 2) - ((LAT - cy) / 0.0004) ** 2)
    profile = {"driver": "GTiff", "width": w, "height": h, "count": 1, "dtype": "float64",
               "crs": "EPSG:4326", "transform": Affine(px, 0.0, lon0, 0.0, -px, lat0)}  # fmt: skip
    with rasterio.open(folder / "crowd.tif", "w", **profile) as dst:
        dst.write(crowd, 1)
    import pyogrio.raw

    to_laea = _to(UTM, LAEA)
    zone = shapely.Polygon([to_laea.transform(x, y) for x, y in ZONE_UTM])
    pts = [shapely.Point(to_laea.transform(x, y)) for x, y in TARGETS_UTM]
    geoms = [zone, *pts]
    kinds = np.array(["nofly", "watch", "watch"], dtype=object)
    pyogrio.raw.write(folder / "map.gpkg", shapely.to_wkb(geoms), [kinds], ["kind"],
                      geometry_type="Unknown", crs=LAEA, driver="GPKG")  # fmt: skip


MISSION = f"""
name = "vienna"
[domain]
crs = "{UTM}"
bounds = [[{X0}, {X0 + SIZE}], [{Y0}, {Y0 + SIZE}]]
spacing = 20.0
[footprints.cam]
shape = "gaussian"
sigma = 40.0
radius = 80.0
[[agents]]
footprint = "cam"
lonlat = {START}
max_speed = 10.0
[agents.export]
altitude = 35.0
speed = 7.0
tolerance = {TOLERANCE}
[[regions]]
shape = "raster"
file = "crowd.tif"
[[layers]]
file = "map.gpkg"
role = "obstacle"
where = "kind = 'nofly'"
[[layers]]
file = "map.gpkg"
role = "targets"
footprint = "cam"
where = "kind = 'watch'"
[controller]
neighborhood = 120.0
cruise_speed = 6.0
alpha = 0.1
beta = 1e5
[safety]
min_separation = 20.0
[simulation]
dt = 0.5
duration = 120.0
"""


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    folder = tmp_path_factory.mktemp("vienna")
    _write_world(folder)
    (folder / "vienna.toml").write_text(MISSION)
    sc = dfs.load_scenario(folder / "vienna.toml")
    res = dfs.simulate(sc)
    res.save(folder / "run", figure=False)
    out, manifest = export_run(folder / "run", FORMATS, scenario=sc)
    return {"folder": folder, "sc": sc, "res": res, "out": out, "manifest": manifest,
            "ds": load_trajectory(folder / "run")}  # fmt: skip


def test_every_format_is_written_with_its_manifest(world):
    out = world["out"]
    assert sorted(world["manifest"]["formats"]) == sorted(FORMATS)
    assert json.loads((out / "export.json").read_text())["formats"].keys() == set(FORMATS)
    for f in ("tracks.geojson", "coverage.tif", "desired.tif", "error.tif", "bag/metadata.yaml"):
        assert (out / f).is_file(), f
    assert len(list((out / "plans").glob("*.plan"))) == 4
    assert len(list((out / "wpl").glob(f"*.tol{TOLERANCE:g}m.waypoints"))) == 4


def test_lonlat_starts_are_where_pyproj_puts_them(world):
    # an independent transform, in EPSG:4326's own axis order (lat, lon)
    t = pyproj.Transformer.from_crs("EPSG:4326", UTM)
    want = np.array([t.transform(lat, lon) for lon, lat in START])
    assert np.allclose(world["sc"].initial_positions, want, atol=1e-6)


def test_layer_in_another_crs_lands_where_it_should(world):
    sc = world["sc"]
    got = sc.target_positions(0.0)
    assert np.allclose(got, np.array(TARGETS_UTM), atol=1e-6)  # LAEA -> UTM, back to the start
    (zone,) = sc.safety.zones
    assert np.allclose(np.sort(zone.vertices, axis=0), np.sort(np.array(ZONE_UTM), axis=0),
                       atol=1e-6)  # fmt: skip


def test_geotiffs_read_back_by_rasterio_with_crs_transform_and_values(world):
    ds, g = world["ds"], world["sc"].grid
    fields = {"desired": ds["final_desired"].values, "error": ds["final_error"].values}
    fields["coverage"] = fields["desired"] - fields["error"]
    for name, values in fields.items():
        with rasterio.open(world["out"] / f"{name}.tif") as src:
            assert pyproj.CRS(src.crs.to_wkt()).equals(pyproj.CRS(UTM))
            assert src.transform == Affine(g.dx, 0.0, X0, 0.0, -g.dy, Y0 + SIZE)
            band = src.read(1)
            # row 0 is the top: cell (i, j) of the field is pixel (ny - 1 - j, i)
            assert np.array_equal(band, values[0].T[::-1])
            # and the pixel at a cell centre's coordinates is that cell
            row, col = src.index(g.xs[3], g.ys[7])
            assert band[row, col] == values[0][3, 7]


def test_the_geotiff_demand_is_reprojected_onto_the_grid(world):
    """D* at each cell equals the analytic crowd at that cell's lon/lat, to the resampling's
    accuracy (a wrong axis order or CRS would put the crowd hundreds of metres away)."""
    sc = world["sc"]
    X, Y = sc.grid.mesh()
    lon, lat = _to(UTM, "EPSG:4326").transform(X, Y)
    cx, cy = _to(UTM, "EPSG:4326").transform(601_500.0, 5_340_700.0)
    crowd = 0.3 * np.exp(-(((lon - cx) / 0.0006) ** 2) - ((lat - cy) / 0.0004) ** 2)
    region = sc.tasks[0].regions[0].values(sc.grid)
    # 5 % of the peak (bilinear over 15 m pixels); one 20 m cell of shift leaves 0.12 (slope
    # up to 0.3 * 0.86 / 44 m)
    assert np.max(np.abs(region - crowd)) < 0.05 * 0.3


def test_wpl_files_load_in_pymavlink_and_follow_the_track(world):
    from pymavlink import mavwp

    ds = world["ds"]
    for path in sorted((world["out"] / "wpl").glob("*.waypoints")):
        a = int(path.name.split("_")[1].split(".")[0])
        wp = mavwp.MAVWPLoader()
        n = wp.load(str(path))
        items = [wp.wp(i) for i in range(n)]
        assert n == len(path.read_text().splitlines()) - 1
        cmds = [it.command for it in items]
        assert cmds[:3] == [16, 22, 178] and cmds[-1] == 21 and set(cmds[3:-1]) <= {16}
        assert items[0].current == 1 and items[1].z == pytest.approx(35.0)
        assert items[2].param2 == pytest.approx(7.0)  # DO_CHANGE_SPEED: 7 m/s
        # the waypoints, back in metres (pyproj, lat/lon order), stay near the recorded track
        t = pyproj.Transformer.from_crs("EPSG:4326", UTM)
        nav = [it for it in items[1:] if it.command in (16, 22)]
        xy = np.array([t.transform(it.x, it.y) for it in nav])
        track = ds["positions"].values[:, a]
        d = shapely.distance(shapely.LineString(xy), shapely.points(track))
        assert d.max() <= TOLERANCE + 0.2  # WPL keeps 1e-6 degrees (0.11 m) of each


def test_qgc_plans_carry_the_documented_keys_and_stay_within_tolerance(world):
    ds = world["ds"]
    t = pyproj.Transformer.from_crs("EPSG:4326", UTM)
    for path in sorted((world["out"] / "plans").glob("*.plan")):
        a = int(path.stem.split("_")[1])
        doc = json.loads(path.read_text())
        assert doc["fileType"] == "Plan" and doc["version"] == 1
        assert {"groundStation", "mission", "geoFence", "rallyPoints"} <= doc.keys()
        m = doc["mission"]
        keys = {"firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "plannedHomePosition"}
        assert m["version"] == 2 and keys | {"items"} <= m.keys()
        items = m["items"]
        assert [it["command"] for it in items][:2] == [22, 178] and items[-1]["command"] == 21
        assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in items)
        lat0, lon0 = START[a][1], START[a][0]
        assert m["plannedHomePosition"][:2] == pytest.approx([lat0, lon0], abs=1e-9)
        nav = [it for it in items if it["command"] in (16, 22)]
        xy = np.array([t.transform(it["params"][4], it["params"][5]) for it in nav])
        d = shapely.distance(shapely.LineString(xy), shapely.points(ds["positions"].values[:, a]))
        assert d.max() <= TOLERANCE * (1 + 1e-9)
        assert doc["dfswarm"]["tolerance_m"] == TOLERANCE and len(nav) < len(ds["time"]) / 2


def test_bag_is_read_back_by_rosbags_and_poses_equal_the_trajectory(world):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ds = world["ds"]
    pos, time = ds["positions"].values, ds["time"].values
    n_agents = pos.shape[1]
    with AnyReader([world["out"] / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        from ruamel.yaml import YAML  # rosbags' own YAML library: metadata.yaml as ROS reads it

        meta = YAML(typ="safe").load(world["out"] / "bag" / "metadata.yaml")
        info = meta["rosbag2_bagfile_information"]
        assert info["storage_identifier"] == "mcap" and info["relative_file_paths"] == ["bag.mcap"]
        custom = info["custom_data"]
        frame = json.loads(custom["dfswarm.map_frame"])
        ox, oy = frame["origin_in_mission_frame"]
        assert (ox, oy) == (X0, Y0)
        lat, lon = frame["origin_wgs84_lat_lon"]
        assert _to("EPSG:4326", UTM).transform(lon, lat) == pytest.approx((X0, Y0), abs=1e-6)
        counts: dict[str, int] = {}
        grids: dict[str, list[np.ndarray]] = {}
        for conn, stamp, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            k = int(np.argmin(np.abs(time - stamp * 1e-9)))
            assert abs(time[k] - stamp * 1e-9) < 1e-9
            if conn.topic == "/swarm/poses":
                got = np.array([[p.position.x + ox, p.position.y + oy] for p in msg.poses])
                assert np.max(np.abs(got - pos[k])) <= 1e-9
                assert msg.header.frame_id == "map"
            elif conn.topic.endswith("/odom"):
                a = int(conn.topic.split("/")[1].split("_")[1])
                p = msg.pose.pose.position
                assert abs(p.x + ox - pos[k, a, 0]) <= 1e-9 and abs(p.y + oy - pos[k, a, 1]) <= 1e-9
                assert p.z == pytest.approx(35.0)
            elif conn.topic == "/swarm/cost":
                assert msg.data == ds["cost"].values[k]
            if conn.topic in ("/swarm/desired", "/swarm/error"):
                grids.setdefault(conn.topic, []).append(np.asarray(msg.data))
            if conn.topic == "/swarm/desired":
                assert (msg.info.width, msg.info.height) == world["sc"].grid.shape
                assert msg.info.origin.position.x == 0.0 and len(msg.data) == world["sc"].grid.size
            elif conn.topic == "/swarm/footprints":
                (m,) = msg.markers  # one support radius: one SPHERE_LIST of every agent
                got = np.array([[q.x + ox, q.y + oy] for q in m.points])
                assert np.max(np.abs(got - pos[k])) <= 1e-9 and m.scale.x == 2 * 80.0
    T = len(time)
    assert counts["/swarm/poses"] == T and counts["/swarm/cost"] == T
    assert counts["/swarm/footprints"] == T
    assert all(counts[f"/agent_{a}/odom"] == T for a in range(n_agents))
    # the fields over the run: 100 frames recomputed from the mission, the last one the run's
    assert counts["/swarm/desired"] == counts["/swarm/error"] == 100
    scale = json.loads(custom["dfswarm.fields"])["tasks"]["task"]["scale"]
    want = np.clip(np.rint(100 * np.maximum(ds["final_error"].values[0], 0) / scale), 0, 100)
    assert np.array_equal(np.asarray(grids["/swarm/error"][-1]).reshape(want.shape[::-1]).T, want)
    assert not np.array_equal(grids["/swarm/error"][0], grids["/swarm/error"][-1])


def test_tracks_geojson_stays_outside_every_keep_out_zone(world):
    """Every exported track point (WGS 84) is outside the zone as the layer file states it
    (EPSG:3035), both taken to UTM independently with pyproj."""
    doc = json.loads((world["out"] / "tracks.geojson").read_text())
    tracks = [f for f in doc["features"] if f["properties"]["kind"] == "track"]
    assert len(tracks) == 4
    import pyogrio.raw

    _, _, wkb, _ = pyogrio.raw.read(world["folder"] / "map.gpkg", where="kind = 'nofly'")
    zone = shapely.transform(shapely.from_wkb(wkb[0]), lambda xy: np.column_stack(
        _to(LAEA, UTM).transform(xy[:, 0], xy[:, 1])))  # fmt: skip
    to_utm = _to("EPSG:4326", UTM)
    for f in tracks:
        c = np.array(f["geometry"]["coordinates"])
        assert c.shape[1] == 3 and np.all(c[:, 2] == 35.0)  # [lon, lat, altitude]
        x, y = to_utm.transform(c[:, 0], c[:, 1])
        assert not shapely.within(shapely.points(np.column_stack([x, y])), zone).any()
        assert len(f["properties"]["times"]) == len(c)


def test_the_swarm_reaches_the_targets_given_in_another_crs(world):
    """Held out: the targets were written in EPSG:3035; the tracks (exported in WGS 84) end on
    them — each target has a drone within a footprint's sigma at the end."""
    doc = json.loads((world["out"] / "tracks.geojson").read_text())
    ends = np.array([f["geometry"]["coordinates"][-1][:2] for f in doc["features"]
                     if f["properties"]["kind"] == "track"])  # fmt: skip
    x, y = _to("EPSG:4326", UTM).transform(ends[:, 0], ends[:, 1])
    for tx, ty in TARGETS_UTM:
        assert np.min(np.hypot(x - tx, y - ty)) < 40.0
    first = np.array([f["geometry"]["coordinates"][0][:2] for f in doc["features"]
                      if f["properties"]["kind"] == "track"])  # fmt: skip
    assert np.allclose(first, START, atol=1e-9)


def test_a_failing_writer_leaves_no_export_directory(world, tmp_path, monkeypatch):
    from dfswarm.output.export import ros2bag

    def broken(run, directory, scenario=None):
        (directory / "half-written").write_text("x")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ros2bag, "write", broken)
    with pytest.raises(OSError):
        export_run(world["folder"] / "run", FORMATS, tmp_path / "exp")
    assert not (tmp_path / "exp").exists() and list(tmp_path.iterdir()) == []


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dfswarm", *args], capture_output=True,
                          text=True, cwd=cwd)  # fmt: skip


@pytest.mark.slow
def test_plans_of_a_run_without_crs_are_refused_in_one_line(tmp_path):
    res = dfs.simulate(dfs.load_scenario("fig4a"), duration=0.5)
    res.save(tmp_path / "r", figure=False)
    with pytest.raises(ExportError, match="no CRS"):
        export_run(tmp_path / "r", ["qgc"])
    p = _cli("export", "r", "--to", "wpl", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "no CRS" in p.stderr
    assert not (tmp_path / "r" / "export").exists()
    p = _cli("run", "fig4a", "--out", "r2", "--export", "qgc", cwd=tmp_path)  # before the run
    assert p.returncode == 2 and "no CRS" in p.stderr and not (tmp_path / "r2").exists()
    p = _cli("export", "r", "--to", "kml", cwd=tmp_path)
    assert p.returncode == 2 and "unknown export format 'kml'" in p.stderr
    # a run without a CRS still gives its GeoTIFFs (no CRS) and its bag (the mission's frame)
    out, _ = export_run(tmp_path / "r", ["geotiff", "ros2bag"])
    with rasterio.open(out / "desired.tif") as src:
        assert src.crs is None


@pytest.mark.slow
def test_the_bundled_survey_runs_and_exports_everything(tmp_path):
    p = _cli("run", "survey", "--out", "s", "--export", "all", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    manifest = json.loads((tmp_path / "s" / "export" / "export.json").read_text())
    assert sorted(manifest["formats"]) == sorted(FORMATS)
    assert manifest["run"] == "s"  # the run's directory, not where it was staged
    assert len(list((tmp_path / "s" / "export" / "plans").glob("*.plan"))) == 8
    plan = json.loads((tmp_path / "s" / "export" / "plans" / "agent_0.plan").read_text())
    assert plan["mission"]["items"][-1]["command"] == 20  # finish = "return"
    # dfswarm export reads the mission again for the bag's fields over time (checked against
    # the run): 100 frames, as with run --export
    p = _cli("export", "s", "--to", "ros2bag", "--out", "b", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    from ruamel.yaml import YAML

    for bag in (tmp_path / "s" / "export" / "bag", tmp_path / "b" / "bag"):
        info = YAML(typ="safe").load(bag / "metadata.yaml")["rosbag2_bagfile_information"]
        fields = json.loads(info["custom_data"]["dfswarm.fields"])
        assert len(fields["times_s"]) == 100 and fields["frames"].startswith("100 of 601")
