"""Write the bundled demand map src/dfswarm/scenarios/demand.png (scenario ``swarm40``).

A 80 x 80 greyscale picture of a 40 m x 40 m field seen from above: three towns of different
size and weight, a village, and a road between two of them, as smooth blobs (seeded, so the
file is reproducible). Run once; the PNG is committed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

OUT = Path(__file__).resolve().parents[1] / "src" / "dfswarm" / "scenarios" / "demand.png"


def main() -> None:
    n = 80
    c = (np.arange(n) + 0.5) * 40.0 / n
    X, Y = np.meshgrid(c, c[::-1])  # row 0 is the top (+y)
    towns = [  # (x, y, radius, weight)
        (28.0, 29.0, 4.5, 1.0),
        (11.0, 26.0, 3.0, 0.8),
        (26.0, 9.0, 3.5, 0.7),
        (8.0, 8.0, 1.5, 0.9),
    ]
    img = np.zeros((n, n))
    for x, y, r, w in towns:
        img = np.maximum(img, w * np.exp(-((X - x) ** 2 + (Y - y) ** 2) / (2 * r**2)))
    # a road from the second town to the third: demand along a segment
    a, b = np.array([11.0, 26.0]), np.array([26.0, 9.0])
    t = np.clip(((X - a[0]) * (b - a)[0] + (Y - a[1]) * (b - a)[1]) / np.sum((b - a) ** 2), 0, 1)
    d2 = (X - (a[0] + t * (b - a)[0])) ** 2 + (Y - (a[1] + t * (b - a)[1])) ** 2
    img = np.maximum(img, 0.35 * np.exp(-d2 / (2 * 0.8**2)))
    img[img < 0.05] = 0.0  # no demand in the open fields
    Image.fromarray(np.round(255 * img).astype(np.uint8), mode="L").save(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
