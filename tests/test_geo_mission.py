"""Georeferenced missions in: the domain's CRS or origin, lonlat keys, GeoTIFF regions and
vector layers, and every bad file refused in one line (exit 2) before anything runs."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rasterio")
pytest.importorskip("pyogrio")

import pyproj
import rasterio
from affine import Affine

import dfswarm as dfs
from dfswarm.mission.load import ScenarioError

BASE = """
[domain]
{domain}
spacing = 20.0
[footprints.s]
shape = "gaussian"
sigma = 30.0
radius = 60.0
[[agents]]
footprint = "s"
{agents}
[simulation]
duration = 1.0
dt = 0.5
"""
UTM = 'crs = "EPSG:32632"\nbounds = [[611000.0, 613000.0], [4840000.0, 4842000.0]]'
START = "lonlat = [[10.39, 43.72]]"
INSIDE = (10.395, 43.715)  # lon, lat within the UTM domain above


def mission(tmp_path: Path, extra: str = "", domain: str = UTM, agents: str = START) -> Path:
    p = tmp_path / "m.toml"
    body = BASE.format(domain=domain, agents=agents)
    if "[[targets]]" not in extra and "[[regions]]" not in extra and "targets" not in extra:
        body += '[[targets]]\nfootprint = "s"\nlonlat = [[10.395, 43.715]]\n'
    p.write_text(body + extra)
    return p


def geojson(tmp_path: Path, features: list, name: str = "zones.geojson") -> str:
    doc = {"type": "FeatureCollection", "features": features}
    (tmp_path / name).write_text(json.dumps(doc))
    return name


def feature(geom: dict, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": geom}


def square(lon: float, lat: float, d: float = 0.001) -> dict:
    ring = [[lon, lat], [lon + d, lat], [lon + d, lat + d], [lon, lat + d], [lon, lat]]
    return {"type": "Polygon", "coordinates": [ring]}


def refused(path: Path) -> str:
    """The CLI's one line for a mission that must not load (and its exit status 2)."""
    p = subprocess.run([sys.executable, "-m", "dfswarm", "validate", str(path)],
                       capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 2, p.stdout + p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr
    return p.stderr


def test_lonlat_keys_become_the_crs_metres(tmp_path):
    extra = """
[[regions]]
shape = "polygon"
lonlat = [[10.40, 43.71], [10.401, 43.71], [10.401, 43.711]]
[[obstacles]]
shape = "disk"
lonlat = [10.392, 43.718]
radius = 20.0
"""
    sc = dfs.load_scenario(mission(tmp_path, extra))
    t = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632")  # (lat, lon) order: independent
    assert np.allclose(sc.initial_positions, [t.transform(43.72, 10.39)], atol=1e-6)
    assert np.allclose(sc.target_positions(0.0), [t.transform(43.715, 10.395)], atol=1e-6)
    verts = sc.tasks[0].regions[0].vertices
    assert np.allclose(verts[1], t.transform(43.71, 10.401), atol=1e-6)
    assert np.allclose(sc.safety.zones[0].center, t.transform(43.718, 10.392), atol=1e-6)
    assert sc.geo["crs"] == "EPSG:32632" and pyproj.CRS(sc.geo["crs_wkt"]).equals("EPSG:32632")


def test_origin_is_the_local_tangent_plane(tmp_path):
    """x, y of a point given in lon/lat equal its east and north in the topocentric frame of the
    origin (PROJ's cart + topocentric: an independent construction), to 1e-6 m."""
    lat0, lon0 = 48.1, 11.5
    domain = f"origin = [{lat0}, {lon0}]\nbounds = [[-1000.0, 1000.0], [-1000.0, 1000.0]]"
    agents = "lonlat = [[11.508, 48.105], [11.49, 48.097]]"
    target = "[[targets]]\nfootprint = 's'\npositions = [[0.0, 0.0]]\n"
    sc = dfs.load_scenario(mission(tmp_path, target, domain=domain, agents=agents))
    topo = pyproj.Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step +proj=cart "
        f"+ellps=WGS84 +step +proj=topocentric +ellps=WGS84 +lat_0={lat0} +lon_0={lon0}"
    )
    for (lon, lat), xy in zip([(11.508, 48.105), (11.49, 48.097)], sc.initial_positions,
                              strict=True):  # fmt: skip
        e, n, _ = topo.transform(lon, lat, 0.0)
        assert np.allclose(xy, [e, n], atol=1e-6)


def test_layers_give_zones_demand_and_targets_with_where(tmp_path):
    lon, lat = INSIDE
    name = geojson(tmp_path, [
        feature(square(lon, lat), kind="nofly", name="a"),
        feature(square(lon + 0.004, lat), kind="crowd", people=0.4),
        feature({"type": "Point", "coordinates": [lon - 0.003, lat]}, kind="watch"),
        feature({"type": "Point", "coordinates": [lon - 0.004, lat]}, kind="other"),
    ])  # fmt: skip
    extra = f"""
[[layers]]
file = "{name}"
role = "obstacle"
where = "kind = 'nofly'"
[[layers]]
file = "{name}"
role = "demand"
where = "kind = 'crowd'"
level = "people"
[[layers]]
file = "{name}"
role = "targets"
footprint = "s"
where = "kind = 'watch'"
"""
    sc = dfs.load_scenario(mission(tmp_path, extra))
    t = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    (zone,) = sc.safety.zones
    assert zone.contains(np.array([t.transform(lon + 0.0005, lat + 0.0005)]))[0]
    (region,) = sc.tasks[0].regions
    assert region.level == 0.4
    targets = sc.target_positions(0.0)
    assert len(targets) == 1  # the 'watch' point, not 'other'
    assert np.allclose(targets[0], t.transform(lon - 0.003, lat), atol=1e-6)


def _geotiff(path: Path, values: np.ndarray, crs: str, west: float, north: float, px: float,
             nodata: float | None = None) -> None:  # fmt: skip
    h, w = values.shape
    with rasterio.open(path, "w", driver="GTiff", width=w, height=h, count=1, dtype="float64",
                       crs=crs, transform=Affine(px, 0.0, west, 0.0, -px, north),
                       nodata=nodata) as dst:  # fmt: skip
        dst.write(values, 1)


def test_geotiff_nodata_is_zero_and_scale_multiplies(tmp_path):
    v = np.full((40, 40), 0.5)
    v[:, :20] = -9999.0  # the western half is nodata
    _geotiff(tmp_path / "d.tif", v, "EPSG:32632", 611000.0, 4842000.0, 50.0, nodata=-9999.0)
    extra = '[[regions]]\nshape = "raster"\nfile = "d.tif"\nscale = 2.0\nresampling = "nearest"\n'
    sc = dfs.load_scenario(mission(tmp_path, extra))
    d = sc.tasks[0].regions[0].values(sc.grid)
    X, _ = sc.grid.mesh()
    assert np.all(d[X < 611990] == 0.0) and np.allclose(d[X > 612010], 1.0)


@pytest.mark.parametrize(
    ("setup", "expect"),
    [
        ("truncated", "cannot read GeoTIFF"),
        ("notjson", "cannot read zones.geojson"),
        ("degrees_no_crs", 'give crs = "EPSG:4326"'),
        ("degrees_as_metres", "lies outside the domain"),
        ("unknown_crs", "unknown CRS 'EPSG:999999'"),
        (
            "geographic_domain",
            "EPSG:32632 (WGS 84 / UTM zone 32N, the zone of the domain's centre)",
        ),
        ("no_overlap", "does not overlap the domain"),
        ("invalid_geometry", "feature 0 (name 'bow'): invalid geometry (Self-intersection"),
        ("empty_layer", "the layer has no features where kind = 'none'"),
        ("missing_property", "feature 1: property 'people' is missing"),
        ("lonlat_without_crs", "needs a georeferenced domain"),
        ("wrong_geometry", "is a Point, and role = 'obstacle' takes polygons"),
    ],
)
@pytest.mark.slow
def test_bad_map_files_are_one_line_and_exit_2(tmp_path, setup, expect):
    lon, lat = INSIDE
    extra, domain, agents = "", UTM, START
    if setup == "truncated":
        _geotiff(tmp_path / "p.tif", np.ones((200, 200)), "EPSG:4326", 10.38, 43.73, 0.0002)
        data = (tmp_path / "p.tif").read_bytes()
        (tmp_path / "p.tif").write_bytes(data[: len(data) // 3])
        extra = '[[regions]]\nshape = "raster"\nfile = "p.tif"\n'
    elif setup == "notjson":
        (tmp_path / "zones.geojson").write_text('{"type": "FeatureCollection", "features": [')
        extra = '[[layers]]\nfile = "zones.geojson"\nrole = "obstacle"\n'
    elif setup in ("degrees_no_crs", "degrees_as_metres"):
        import pyogrio.raw
        import shapely

        geom = shapely.box(lon, lat, lon + 0.001, lat + 0.001)
        crs = None if setup == "degrees_no_crs" else "EPSG:32632"  # states metres, holds degrees
        with warnings.catch_warnings():  # pyogrio warns of the missing CRS: that is the point
            warnings.simplefilter("ignore")
            pyogrio.raw.write(tmp_path / "z.gpkg", shapely.to_wkb([geom]), [], [], crs=crs,
                              geometry_type="Polygon", driver="GPKG")  # fmt: skip
        extra = '[[layers]]\nfile = "z.gpkg"\nrole = "obstacle"\n'
    elif setup == "unknown_crs":
        domain = UTM.replace("EPSG:32632", "EPSG:999999")
    elif setup == "geographic_domain":
        domain = 'crs = "EPSG:4326"\nbounds = [[10.38, 10.41], [43.70, 43.73]]'
    elif setup == "no_overlap":
        _geotiff(tmp_path / "far.tif", np.ones((10, 10)), "EPSG:4326", 2.0, 48.0, 0.001)
        extra = '[[regions]]\nshape = "raster"\nfile = "far.tif"\n'
    elif setup == "invalid_geometry":
        bow = {"type": "Polygon", "coordinates": [[[lon, lat], [lon + 0.001, lat + 0.001],
               [lon + 0.001, lat], [lon, lat + 0.001], [lon, lat]]]}  # fmt: skip
        name = geojson(tmp_path, [feature(bow, name="bow")])
        extra = f'[[layers]]\nfile = "{name}"\nrole = "obstacle"\n'
    elif setup == "empty_layer":
        name = geojson(tmp_path, [feature(square(lon, lat), kind="nofly")])
        extra = f'[[layers]]\nfile = "{name}"\nrole = "obstacle"\nwhere = "kind = \'none\'"\n'
    elif setup == "missing_property":
        name = geojson(tmp_path, [feature(square(lon, lat), people=1.0),
                                  feature(square(lon + 0.002, lat), people=None)])  # fmt: skip
        extra = f'[[layers]]\nfile = "{name}"\nrole = "demand"\nlevel = "people"\n'
    elif setup == "lonlat_without_crs":
        domain = "bounds = [[0.0, 1000.0], [0.0, 1000.0]]"
    elif setup == "wrong_geometry":
        name = geojson(tmp_path, [feature({"type": "Point", "coordinates": [lon, lat]})])
        extra = f'[[layers]]\nfile = "{name}"\nrole = "obstacle"\n'
    line = refused(mission(tmp_path, extra, domain=domain, agents=agents))
    assert expect in line, line
    assert "m.toml:" in line


def test_without_the_geo_extra_the_mission_names_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyproj", None)  # as if it were not installed
    with pytest.raises(ScenarioError, match=r'pip install "dfswarm\[geo\]"'):
        dfs.load_scenario(mission(tmp_path))


def test_a_plain_mission_imports_no_geo_package_and_has_no_georeference():
    code = (
        "import sys, dfswarm as dfs\n"
        "sc = dfs.load_scenario('fig4a')\n"
        "assert sc.geo is None\n"
        "print(','.join(m for m in ('pyproj', 'rasterio', 'shapely', 'pyogrio', 'rosbags',\n"
        "      'pymavlink') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
