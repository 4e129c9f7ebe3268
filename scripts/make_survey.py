"""Make the bundled ``survey`` example's map files from numbers chosen here (no survey data):

- ``survey_people.tif``: where people may be over central Pisa, Italy, as a GeoTIFF in WGS 84
  (EPSG:4326, so that loading it exercises the reprojection onto the mission's UTM grid): a
  sum of Gaussian crowds placed by hand at the Piazza dei Miracoli, the Piazza dei Cavalieri
  and along the Arno, peak densities 0.5-0.9 (a made-up unit: the sensor's amplitude is 1);
- ``survey_zones.geojson``: two no-fly polygons (around the Leaning Tower, and over the
  Santa Chiara hospital's grounds) and three points to watch (bridges and a gate), in WGS 84.

The shapes and numbers are illustrative, not surveyed. Run from the repository root:

    python scripts/make_survey.py        # rewrites src/dfswarm/scenarios/survey_*
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rasterio
from affine import Affine

OUT = Path(__file__).resolve().parents[1] / "src" / "dfswarm" / "scenarios"

# the raster: 0.0001 degree pixels (about 8 m east, 11 m north) over the mission's area
WEST, NORTH, PIXEL, WIDTH, HEIGHT = 10.3880, 43.7265, 0.0001, 190, 130
CROWDS = [  # lon, lat, peak, spread east (m), spread north (m)
    (10.3955, 43.7232, 0.9, 90.0, 50.0),  # Piazza dei Miracoli, the lawn before the cathedral
    (10.4005, 43.7193, 0.7, 45.0, 45.0),  # Piazza dei Cavalieri
    (10.4030, 43.7170, 0.5, 140.0, 25.0),  # Lungarno, north bank, east of Ponte di Mezzo
]
ZONES = [  # name, (lon, lat) vertices
    ("Leaning Tower", [(10.39630, 43.72275), (10.39690, 43.72275), (10.39690, 43.72318),
                       (10.39630, 43.72318)]),
    ("Santa Chiara hospital", [(10.39850, 43.71960), (10.39880, 43.72060), (10.39700, 43.72060),
                               (10.39690, 43.71990), (10.39740, 43.71960)]),
]  # fmt: skip
WATCH = [  # name, lon, lat
    ("Ponte di Mezzo", 10.40190, 43.71635),
    ("Ponte Solferino", 10.39430, 43.71590),
    ("Porta Santa Maria", 10.39250, 43.72260),
]


def people() -> np.ndarray:
    lon = WEST + PIXEL * (np.arange(WIDTH) + 0.5)
    lat = NORTH - PIXEL * (np.arange(HEIGHT) + 0.5)
    LON, LAT = np.meshgrid(lon, lat)
    m_lon = 111_320.0 * np.cos(np.radians(43.72))  # metres per degree, near enough here
    out = np.zeros_like(LON)
    for x, y, peak, sx, sy in CROWDS:
        dx, dy = (LON - x) * m_lon, (LAT - y) * 110_950.0
        out += peak * np.exp(-((dx / sx) ** 2) - (dy / sy) ** 2)
    return out.astype(np.float32)


def main() -> None:
    profile = {"driver": "GTiff", "width": WIDTH, "height": HEIGHT, "count": 1,
               "dtype": "float32", "crs": "EPSG:4326", "compress": "deflate", "nodata": -1.0,
               "transform": Affine(PIXEL, 0.0, WEST, 0.0, -PIXEL, NORTH)}  # fmt: skip
    with rasterio.open(OUT / "survey_people.tif", "w", **profile) as dst:
        dst.write(people(), 1)
        dst.update_tags(what="illustrative density of people (made-up numbers, see "
                        "scripts/make_survey.py)")  # fmt: skip
    features = [
        {"type": "Feature", "properties": {"name": name, "kind": "nofly"},
         "geometry": {"type": "Polygon", "coordinates": [[*map(list, ring), list(ring[0])]]}}
        for name, ring in ZONES
    ] + [
        {"type": "Feature", "properties": {"name": name, "kind": "watch"},
         "geometry": {"type": "Point", "coordinates": [lon, lat]}}
        for name, lon, lat in WATCH
    ]  # fmt: skip
    doc = {"type": "FeatureCollection", "name": "survey_zones", "features": features}
    (OUT / "survey_zones.geojson").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT / 'survey_people.tif'} and {OUT / 'survey_zones.geojson'}")


if __name__ == "__main__":
    main()
