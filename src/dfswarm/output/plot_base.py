"""What every figure of :mod:`dfswarm.output.plot` shares: pyplot on demand (Agg without a
display), axes, colours and the limits that keep huge swarms quick to draw."""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..sim.result import Result

# Categories of the mode raster: the control mode of active agents, else the agent's status.
_MODE_CATS = (
    ("not yet joined", "#ffffff"),
    ("gradient", "#2a9d8f"),
    ("potential field", "#e9c46a"),
    ("lost", "#4d4d4d"),
    ("outside command", "#8e7cc3"),
    ("baseline law", "#5b8bd0"),
)
_TRACK_CMAP = "tab10"
_DPI = 130
MAX_TRACKS = 500  # a huge swarm: this many tracks drawn (evenly chosen), every agent's end
MAX_TRACK_POINTS = 400  # samples per drawn track
MAX_CONTOUR_CELLS = 1000  # per axis, for the D* outline
MAX_NUMBERED = 30  # agents labelled with their number on tracks, mode rows and animations


def _pyplot():
    """matplotlib.pyplot, choosing Agg first when nothing else is set and there is no display."""
    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        headless = sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        )
        if headless:
            import matplotlib

            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax: Axes | None, **subplot_kw) -> Axes:
    if ax is not None:
        return ax
    plt = _pyplot()
    _, ax = plt.subplots(subplot_kw=subplot_kw or None, layout="constrained")
    return ax


def _colour(i: int, n: int):
    import matplotlib as mpl

    cmap = mpl.colormaps[_TRACK_CMAP if n <= 10 else "tab20"]
    return cmap(i % cmap.N)


def _thin_agents(n: int, limit: int = MAX_TRACKS) -> np.ndarray:
    """Indices of the agents whose tracks are drawn: all of them, or ``limit`` evenly spread."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(int))


def _circle_visible(centre, radius: float, bounds) -> bool:
    """Whether a circle's outline crosses the box (one that holds the whole box is not)."""
    (x0, x1), (y0, y1) = bounds
    cx, cy = float(centre[0]), float(centre[1])
    far = max(np.hypot(x - cx, y - cy) for x in (x0, x1) for y in (y0, y1))
    near = np.hypot(cx - min(max(cx, x0), x1), cy - min(max(cy, y0), y1))
    return bool(np.isfinite(radius) and near <= radius <= far)


def _extent(result: Result) -> tuple[float, float, float, float]:
    (x0, x1), (y0, y1) = result.scenario.grid.bounds
    return (x0, x1, y0, y1)


def _reach(footprint) -> float:
    """Radius drawn around a target: its support (σ for an untruncated Gaussian)."""
    from ..core.footprints import GaussianFootprint

    if isinstance(footprint, GaussianFootprint):
        return footprint.radius if footprint.radius is not None else footprint.sigma
    return float(footprint.support)


def _oriented_agents(result: Result) -> np.ndarray:
    """Which agents carry a DF that turns with their heading (per agent, in agent order)."""
    from collections.abc import Mapping

    flags = []
    for g in result.scenario.all_groups():
        fps = g.footprints.values() if isinstance(g.footprints, Mapping) else [g.footprints]
        flags += [any(getattr(fp, "oriented", False) for fp in fps)] * len(g)
    out = np.zeros(result.positions.shape[1], dtype=bool)
    out[: len(flags)] = flags[: len(out)]
    return out


def _check_task(result: Result, task: int) -> int:
    m = len(result.task_names)
    if not -m <= task < m:
        raise ValueError(f"task index {task} out of range (the result has {m} tasks)")
    return task % m
