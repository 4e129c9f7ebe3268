"""``tracks.geojson``: the run on the map, in WGS 84 (RFC 7946: longitude, latitude, altitude).

One LineString per agent (every recorded sample from when it joins to its last active one,
with the times, its group and its final status as properties), one Point per target (where
it first exists) and one Polygon per keep-out zone. Geometry is shapely's GeoJSON mapping;
the FeatureCollection is plain JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ...sim.state import STATUS_NAMES
from .run import RunData, need


def _lonlat(run: RunData, geom: Any) -> Any:
    shapely = need("shapely", "the GeoJSON export")

    def move(xy: np.ndarray) -> np.ndarray:
        lon, lat = run.to_lonlat(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    return shapely.transform(geom, move)


def features(run: RunData) -> list[dict[str, Any]]:
    shapely = need("shapely", "the GeoJSON export")
    out = []
    for a in range(run.n_agents):
        samples = run.present(a)
        if samples.size == 0:
            continue
        xy = run.positions[samples, a]
        lon, lat = run.to_lonlat(xy[:, 0], xy[:, 1])
        alt, reference = run.elevation(a, samples)
        coords = np.column_stack([lon, lat, alt])
        if len(coords) == 1:  # a LineString needs two positions
            coords = np.vstack([coords, coords])
        out.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords.tolist()},
                "properties": {
                    "kind": "track",
                    "agent": a,
                    "group": run.groups[run.group_of[a]] if run.groups else "",
                    "status": STATUS_NAMES[int(run.status[-1, a])],
                    "times": run.time[samples].tolist(),
                    "altitude": reference,
                },
            }
        )
    for w in range(run.target_positions.shape[1]):
        tp = run.target_positions[:, w]
        ok = np.flatnonzero(~np.isnan(tp[:, 0]))
        if ok.size == 0:
            continue
        lon, lat = run.to_lonlat(tp[ok[:1], 0], tp[ok[:1], 1])
        out.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [float(lon[0]), float(lat[0])]},
                "properties": {
                    "kind": "target",
                    "target": w,
                    "time": float(run.time[ok[0]]),
                    "task": run.task_names[int(run.target_task[w])],
                },
            }
        )
    for i, z in enumerate(run.zones()):
        if z["shape"] == "disk":
            geom = shapely.Point(z["center"]).buffer(z["radius"], quad_segs=32)
        else:
            geom = shapely.Polygon(z["vertices"])
        mapped = json.loads(shapely.to_geojson(_lonlat(run, geom)))
        out.append(
            {
                "type": "Feature",
                "geometry": mapped,
                "properties": {"kind": "keep-out zone", "zone": i, "shape": z["shape"]},
            }
        )
    return out


def write(run: RunData, directory: Path) -> list[dict[str, Any]]:
    run.require_crs("the GeoJSON export")
    feats = features(run)
    doc = {"type": "FeatureCollection", "name": run.name, "features": feats}
    path = directory / "tracks.geojson"
    path.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")
    n = sum(f["properties"]["kind"] == "track" for f in feats)
    return [{"file": path.name, "tracks": n, "features": len(feats), "crs": "WGS 84"}]
