"""Draw docs/survey.png: the bundled ``survey`` run's exported tracks over its map, in
longitude and latitude, from the files alone (the input GeoTIFF and GeoJSON, and the export's
tracks.geojson).

    dfswarm run survey --out runs/s --export all
    python scripts/plot_survey.py runs/s docs/survey.png
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import rasterio

SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "dfswarm" / "scenarios"


def main(run: Path, out: Path) -> None:
    with rasterio.open(SCENARIOS / "survey_people.tif") as src:
        people = src.read(1)
        west, south, east, north = src.bounds
    zones = json.loads((SCENARIOS / "survey_zones.geojson").read_text())["features"]
    tracks = json.loads((run / "export" / "tracks.geojson").read_text())["features"]
    fig, ax = plt.subplots(figsize=(8.2, 6.4), dpi=130)
    im = ax.imshow(people, extent=(west, east, south, north), cmap="Oranges", vmin=0,
                   origin="upper", interpolation="bilinear")  # fmt: skip
    fig.colorbar(im, ax=ax, shrink=0.75, label="people (survey_people.tif, made-up density)")
    for f in zones:
        g, name = f["geometry"], f["properties"]["name"]
        if g["type"] == "Polygon":
            ring = np.array(g["coordinates"][0])
            zone = "no-fly zone" if name == "Leaning Tower" else None
            ax.fill(ring[:, 0], ring[:, 1], facecolor="0.45", edgecolor="k", hatch="//",
                    alpha=0.8, label=zone)  # fmt: skip
            ax.annotate(name, ring.max(axis=0), fontsize=8, xytext=(3, 0),
                        textcoords="offset points")  # fmt: skip
        else:
            lon, lat = g["coordinates"]
            ax.plot(lon, lat, "kx", ms=9, mew=2.2,
                    label="point to watch" if name == "Ponte di Mezzo" else None)  # fmt: skip
            ax.annotate(name, (lon, lat), fontsize=8, xytext=(5, 4), textcoords="offset points")
    colors = plt.get_cmap("tab10").colors
    for i, f in enumerate(t for t in tracks if t["properties"]["kind"] == "track"):
        c = np.array(f["geometry"]["coordinates"])
        col = colors[i % 10]
        ax.plot(c[:, 0], c[:, 1], color=col, lw=1.4)
        ax.plot(*c[0, :2], "o", mfc="white", mec=col, ms=6)
        ax.plot(*c[-1, :2], "s", color=col, mec="k", ms=6)
    ax.plot([], [], "o", mfc="white", mec="k", label="start (launch site)")
    ax.plot([], [], "s", color="0.6", mec="k", label="end (t = 300 s)")
    ax.plot([], [], "-", color=colors[0], label="track (tracks.geojson)")
    ax.set_aspect(1 / math.cos(math.radians(43.72)))  # metres the same both ways
    ax.set_xlim(10.3883, 10.4066)
    ax.set_ylim(43.7135, 43.7245)
    ax.set_xlabel("longitude (°E, WGS 84)")
    ax.set_ylabel("latitude (°N, WGS 84)")
    ax.ticklabel_format(useOffset=False)
    ax.set_title("survey: 8 drones over central Pisa, simulated in UTM 32N, exported to WGS 84",
                 fontsize=10)  # fmt: skip
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
