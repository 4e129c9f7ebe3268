"""An RGB frame of a mission's instant, drawn with NumPy: white where the task is done, red
where error remains (max(0, E), summed over tasks), the desired field D* as a pale blue
underlay, active agents as dark disks."""

from __future__ import annotations

import numpy as np

MIN_PIXELS = 256  # the shorter side of the frame, at least


def frame(mission) -> np.ndarray:
    """(H, W, 3) uint8 image of the current state (y up, x to the right)."""
    sim, ev, state = mission.sim, mission.evaluation, mission.state
    fs = ev.fields
    err = np.asarray(sum(np.maximum(e, 0.0) for e in fs.error))
    des = np.asarray(sum(fs.desired))
    e = err / max(float(err.max()), 1e-12)
    d = des / max(float(des.max()), 1e-12)
    rgb = np.ones((*err.shape, 3))
    rgb[..., 0] -= 0.25 * d * (1 - e)  # D* already covered: pale blue
    rgb[..., 1] -= 0.8 * e + 0.1 * d
    rgb[..., 2] -= 0.8 * e
    grid = sim.grid
    scale = max(1, -(-MIN_PIXELS // min(grid.nx, grid.ny)))
    img = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    # agents: disks of ~1.5 % of the frame
    px, py = img.shape[0], img.shape[1]
    r = max(2.0, 0.015 * min(px, py))
    ii, jj = np.mgrid[0:px, 0:py]
    (x0, _), (y0, _) = grid.bounds
    for p in state.positions[state.active]:
        ci = (p[0] - x0) / grid.dx * scale
        cj = (p[1] - y0) / grid.dy * scale
        lo_i, hi_i = int(max(0, ci - r - 1)), int(min(px, ci + r + 2))
        lo_j, hi_j = int(max(0, cj - r - 1)), int(min(py, cj + r + 2))
        di = ii[lo_i:hi_i, lo_j:hi_j] + 0.5 - ci
        dj = jj[lo_i:hi_i, lo_j:hi_j] + 0.5 - cj
        img[lo_i:hi_i, lo_j:hi_j][di * di + dj * dj <= r * r] = (0.1, 0.1, 0.3)
    # arrays are [x, y]: rows of the picture are y, from the top
    return (np.clip(img.transpose(1, 0, 2)[::-1], 0, 1) * 255).astype(np.uint8)
