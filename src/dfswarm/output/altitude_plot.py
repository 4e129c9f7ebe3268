"""Altitude in the pictures of an aerial run: a side panel of each agent's altitude against
time, and each agent's final ground footprint outlined on the map (its radius from the
altitude, for the DFs that depend on it)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .plot_base import _axes, _colour

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..sim.result import Result

MAX_LINES = 60  # more agents: a sample of their altitude lines


def plot_altitudes(result: Result, ax: Axes | None = None) -> list[Any]:
    """Each agent's altitude above take-off against time (in its track's colour)."""
    ax = _axes(ax)
    z = result.altitudes
    if z is None:
        raise ValueError("the run has no altitudes (a planar mission)")
    n = z.shape[1]
    step = max(1, -(-n // MAX_LINES))
    lines = []
    for a in range(0, n, step):
        # dashed every other agent: agents at the same altitude stay visible
        (ln,) = ax.plot(result.time, z[:, a], color=_colour(a, n), lw=1.6,
                        ls="-" if a % 2 == 0 else (0, (4, 3)), label=str(a))  # fmt: skip
        lines.append(ln)
    if len(lines) <= 12:
        ax.legend(title="agent", fontsize="small", ncols=min(len(lines), 6), loc="best")
    ax.set_ylabel("altitude above take-off")
    ax.set_xlabel("time [s]")
    ax.set_title("altitude (on the map, dash-dot: each agent's final ground footprint)",
                 loc="left")  # fmt: skip
    ax.grid(alpha=0.3)
    return lines


def draw_ground_footprints(result: Result, ax: Axes) -> list[Any]:
    """Outline each agent's final ground footprint (dash-dot, in its colour) with its
    altitude written beside its end; nothing for a planar run."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.patheffects import withStroke

    from ..core.altitude import AltitudeFootprint, CameraFootprint

    z = result.altitudes
    if z is None:
        return []
    groups = result.groups or result.scenario.all_groups()
    pos = result.positions[-1]
    n = pos.shape[0]
    task0 = result.task_names[0]
    out: list[Any] = []
    halo = withStroke(linewidth=3, foreground="white")  # readable over tracks and fields
    a = 0
    for g in groups:
        fps = [fp for fp in g.task_footprints(task0).values() if isinstance(fp, AltitudeFootprint)]
        for _ in range(len(g)):
            p, h = pos[a], z[-1, a]
            if fps and not (np.isnan(p).any() or np.isnan(h)) and a < MAX_LINES:
                member = fps[0].at(float(h))
                r = float(getattr(member, "radius", getattr(member, "half_side", member.support)))
                kw = {"fill": False, "ls": "-.", "lw": 1.4, "ec": _colour(a, n), "zorder": 6}
                square = isinstance(fps[0], CameraFootprint) and fps[0].view == "square"
                patch = Rectangle((p[0] - r, p[1] - r), 2 * r, 2 * r, **kw) if square \
                    else Circle((p[0], p[1]), r, **kw)  # fmt: skip
                ax.add_patch(patch)
                out.append(patch)
                out.append(ax.annotate(f"z = {h:.2g}", (p[0], p[1]), xytext=(7, -4),
                                       textcoords="offset points", ha="left", va="top",
                                       color=_colour(a, n), fontsize="small", fontweight="bold",
                                       zorder=7, path_effects=[halo]))  # fmt: skip
            a += 1
    return out
