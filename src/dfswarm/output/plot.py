"""Figures of a :class:`dfswarm.simulate.Result` (matplotlib; every function takes ``ax=``).

* :func:`plot_trajectories` — agents' tracks over the final coverage, targets and their reach;
* :func:`plot_cost` — the mission cost (and each task's) against time;
* :func:`plot_modes` / :func:`plot_membership` — agents × time rasters of the control mode
  and of which tasks each agent serves;
* :func:`plot_error_surface` — the final task error E = D* − D;
* :func:`plot_result` — all of the above in one figure (or the trajectories on a given ax).

pyplot is imported only when a function has to create a figure itself, with the Agg backend
when there is no display. Saving goes through :func:`save_figure` (atomic).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sim.state import Status
from .altitude_plot import draw_ground_footprints, plot_altitudes
from .panels import plot_cost, plot_error_surface, plot_membership, plot_modes
from .plot_base import (
    _DPI,
    MAX_CONTOUR_CELLS,
    MAX_NUMBERED,
    MAX_TRACK_POINTS,
    MAX_TRACKS,
    _axes,
    _check_task,
    _circle_visible,
    _colour,
    _extent,
    _oriented_agents,
    _pyplot,
    _reach,
    _thin_agents,
)
from .text import printable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sim.result import Result


# ------------------------------------------------------------------ trajectories
def plot_trajectories(
    result: Result,
    ax: Axes | None = None,
    task: int = 0,
    *,
    background: str | None = "current",
    legend: bool = True,
) -> dict[str, Any]:
    """Agents' tracks over the final DF of one task; targets as ×, their reach as circles.

    ``background``: ``"current"`` (the final coverage D, default), ``"desired"`` (D*),
    ``"error"`` (E = D* − D) or None. The desired DF is outlined at half its maximum either
    way. Tracks start at a circle (with the agent's number, up to MAX_NUMBERED agents) and end
    at a square, or at a cross for a lost agent; moving
    targets' paths are dashed; an agent that turned has an arrow for its final heading.
    Returns the artists by kind (a dict of lists).
    """
    from matplotlib.patches import Circle
    from matplotlib.patheffects import withStroke

    ax = _axes(ax)
    task = _check_task(result, task)
    sc = result.scenario
    g = sc.grid
    desired = np.asarray(result.final_desired[task])
    error = np.asarray(result.final_error[task])
    current = desired - error
    artists: dict[str, Any] = {
        "background": None,
        "desired": [],
        "tracks": [],
        "starts": [],
        "ends": [],
        "headings": [],
        "targets": [],
        "reach": [],
        "target_paths": [],
        "numbers": [],
    }

    if background is not None:
        fields = {
            "current": (current, "Blues", "final coverage D"),
            "desired": (desired, "Blues", "desired DF D*"),
            "error": (error, "RdBu_r", "final error E = D* − D"),
        }
        if background not in fields:
            raise ValueError(f"background must be one of {sorted(fields)} or None")
        values, cmap, label = fields[background]
        if background == "error":  # symmetric about 0: red still wanted, blue over-covered
            vmax = float(np.max(np.abs(values))) or 1.0
            vmin = -vmax
        else:
            vmin, vmax = 0.0, max(float(values.max()), 1e-12)
        im = ax.imshow(
            values.T,
            origin="lower",
            extent=_extent(result),
            cmap=cmap,
            vmin=vmin,
            vmax=vmax,
            interpolation="bilinear",
            aspect="equal",
        )
        im.set_label(label)
        artists["background"] = im
    # every task's D* outlined (in the task's colour when M > 1): at half its maximum, or at
    # half the faintest region's level so that a broad low region shows beside strong spots
    multi = len(result.task_names) > 1
    if min(g.shape) > 1:
        # a huge grid: outline from every s-th cell (a contour over 10^8 cells takes minutes)
        s = max(1, -(-max(g.shape) // MAX_CONTOUR_CELLS))
        X, Y = (m[::s, ::s] for m in g.mesh())
        for k, dk in enumerate(result.final_desired):
            dk = np.asarray(dk)[::s, ::s]
            levels = [r.level for r in sc.tasks[k].regions if r.level > 0]
            level = 0.5 * min(levels) if levels else 0.5 * dk.max()
            if dk.max() > 0:
                artists["desired"].append(
                    ax.contour(
                        X,
                        Y,
                        dk,
                        levels=[level],
                        colors=f"C{k}" if multi else "#c0392b",
                        linewidths=1.6 if k == task else 1.1,
                        linestyles="dashed",
                        alpha=0.9,
                    )
                )

    # targets: the chosen task's in black, other tasks' in grey
    tp = result.target_positions
    targets = [tg for t in sc.tasks for tg in t.targets]
    for w, tg in enumerate(targets):
        track = tp[:, w] if tp.size else np.empty((0, 2))
        seen = ~np.isnan(track[:, 0])
        if not seen.any():
            continue
        mine = int(result.target_task[w]) == task
        colour = "black" if mine else "0.55"
        if tg.moving:
            # above the agents' tracks: an agent that follows its target must not hide the path
            (ln,) = ax.plot(track[:, 0], track[:, 1], ls="--", lw=1.0, color=colour, zorder=4.5)
            artists["target_paths"].append(ln)
        last = track[np.flatnonzero(seen)[-1]]
        artists["targets"].append(
            # above every agent marker: a target must never be hidden by an agent that reached it
            ax.plot(*last, marker="x", ms=9, mew=2.2, color=colour, ls="none", zorder=8)[0]
        )
        reach = _reach(tg.footprint)
        if _circle_visible(last, reach, g.bounds):  # a circle round the whole box draws nothing
            circ = Circle(last, reach, fill=False, ec=colour, lw=1.0, ls=":", zorder=3)
            ax.add_patch(circ)
            artists["reach"].append(circ)

    artists["zones"] = _draw_zones(ax, sc)

    # agents
    pos = result.positions
    n = pos.shape[1]
    lost = result.status[-1] == Status.LOST
    oriented = _oriented_agents(result)
    (x0, x1), (y0, y1) = g.bounds
    span = max(x1 - x0, y1 - y0)
    drawn = _thin_agents(n)
    few = len(drawn) == n
    numbered = n <= MAX_NUMBERED
    if not few:  # a huge swarm: every agent's end in one artist, a sample of the tracks
        _swarm_ends(ax, pos, lost, artists)
    step = max(1, len(pos) // MAX_TRACK_POINTS)
    for a in drawn:
        xy = pos[:, a]
        ok = ~np.isnan(xy[:, 0])
        if not ok.any():
            continue
        c = _colour(a, n)
        first, last = xy[np.flatnonzero(ok)[0]], xy[np.flatnonzero(ok)[-1]]
        track = np.vstack([xy[::step], xy[-1:]])
        (ln,) = ax.plot(
            track[:, 0], track[:, 1], color=c, lw=1.4 if few else 0.5, alpha=0.9, zorder=4
        )
        artists["tracks"].append(ln)
        if not few:
            continue
        (start,) = ax.plot(*first, marker="o", ms=6, mfc="white", mec=c, mew=1.6, zorder=5)
        # a lost agent's cross stays on top: it is the one thing not to miss
        end = (
            {"marker": "X", "ms": 9, "mfc": c, "mec": "black", "mew": 0.8, "zorder": 7}
            if lost[a]
            else {"marker": "s", "ms": 6, "mfc": c, "mec": "black", "mew": 0.6, "zorder": 6}
        )
        (e,) = ax.plot(*last, ls="none", **end)
        artists["starts"].append(start)
        artists["ends"].append(e)
        if numbered:  # its number at its start, as in the mode panel's rows
            halo = [withStroke(linewidth=2.5, foreground="white")]
            number = ax.annotate(str(int(a)), first, xytext=(4, 4), textcoords="offset points",
                                 color=c, fontsize="small", fontweight="bold", zorder=7.5,
                                 path_effects=halo)  # fmt: skip
            artists["numbers"].append(number)
        th = result.headings[ok, a]
        if oriented[a]:  # its DF turns with it: show where it faces at the end
            arrow = ax.annotate(
                "",
                xy=last + 0.06 * span * np.array([np.cos(th[-1]), np.sin(th[-1])]),
                xytext=last,
                arrowprops={"arrowstyle": "-|>", "color": c, "lw": 1.6, "shrinkA": 0},
                zorder=6,
            )
            if arrow.arrow_patch is not None:  # made by arrowprops
                arrow.arrow_patch.set_path_effects([withStroke(linewidth=3.2, foreground="white")])
            artists["headings"].append(arrow)

    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    name = f" — task {result.task_names[task]}" if len(result.task_names) > 1 else ""
    ax.set_title(f"{printable(sc.name)}: trajectories ({result.law}){name}")
    if legend:
        handles = legend_handles(result, artists)
        # below the axes: the legend never hides a target or a track
        artists["legend"] = ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.09),
            ncol=min(4, len(handles)),
            fontsize="small",
            frameon=False,
        )
    return artists


def legend_handles(result: Result, artists: dict[str, Any]) -> list:
    """The legend entries of a trajectory panel: what its markers and lines mean (start, end,
    lost, target, paths, reach, zones, D* outlines), for the kinds drawn in ``artists``."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    multi = len(result.task_names) > 1
    lost = result.status[-1] == Status.LOST
    handles: list[Any] = [
        Line2D([], [], marker="o", ls="none", mfc="white", mec="0.2", label="start"),
        Line2D([], [], marker="s", ls="none", mfc="0.5", mec="black", label="end"),
    ]
    if lost.any():
        handles.append(
            Line2D([], [], marker="X", ls="none", mfc="0.5", mec="black", ms=8, label="lost")
        )
    if artists["targets"]:
        handles.append(Line2D([], [], marker="x", ls="none", color="black", mew=2, label="target"))
    if artists["target_paths"]:
        handles.append(Line2D([], [], ls="--", color="black", label="target path"))
    if artists["reach"]:
        handles.append(
            Line2D(
                [], [], ls=":", color="black", marker="o", ms=11, mfc="none", mew=0,
                label="target DF reach (σ or support)",
            )
        )  # fmt: skip
    for k, name in enumerate(result.task_names):
        if multi and result.final_desired[k].max() > 0:
            handles.append(Line2D([], [], ls="--", color=f"C{k}", label=f"D* {name} (outline)"))
    if artists["zones"]:
        handles.append(Patch(fc="0.35", ec="black", hatch="//", label="keep-out zone"))
    if artists["desired"] and not multi:
        handles.append(Line2D([], [], ls="--", color="#c0392b", label="D* (outline)"))
    return handles


def _swarm_ends(ax: Axes, pos: np.ndarray, lost: np.ndarray, artists: dict) -> None:
    """Every agent's final position as one scatter (lost agents as crosses on top)."""
    seen = ~np.isnan(pos[:, :, 0])
    idx = np.where(seen.any(axis=0), len(pos) - 1 - np.argmax(seen[::-1], axis=0), 0)
    last = pos[idx, np.arange(pos.shape[1])]
    ok = seen.any(axis=0)
    styles: tuple[tuple[np.ndarray, dict[str, Any]], ...] = (
        (ok & ~lost, {"marker": "s", "ms": 2.5, "mfc": "0.25", "mec": "none", "zorder": 6}),
        (ok & lost, {"marker": "X", "ms": 5, "mfc": "black", "mec": "none", "zorder": 7}),
    )
    for mask, style in styles:
        if mask.any():
            artists["ends"].append(ax.plot(last[mask, 0], last[mask, 1], ls="none", **style)[0])


def _draw_zones(ax: Axes, scenario) -> list:
    """The keep-out zones of ``[[obstacles]]`` (grey, hatched)."""
    from matplotlib.patches import Circle, Polygon

    cfg = getattr(scenario, "safety", None)
    out = []
    for z in cfg.zones if cfg is not None else ():
        style = {"fc": "0.35", "ec": "black", "hatch": "//", "alpha": 0.6, "zorder": 3.5}
        patch: Circle | Polygon
        if hasattr(z, "radius"):
            patch = Circle(z.center, z.radius, **style)
        else:
            patch = Polygon(np.asarray(z.vertices), closed=True, **style)
        ax.add_patch(patch)
        out.append(patch)
    return out


# ------------------------------------------------------------------ composite
def plot_communication_graph(result: Result, ax: Axes | None = None, sample: int = -1):
    """The communication graph at one recorded sample (default: the last): a line between
    every two active agents within range. Returns the LineCollection (None without a graph)."""
    from matplotlib.collections import LineCollection

    ax = _axes(ax)
    c = getattr(result.scenario, "communication", None)
    if c is None or c.is_global:
        return None
    p = result.positions[sample]
    act = np.flatnonzero(result.status[sample] == 1)
    if act.size < 2:
        return None
    q = p[act]
    d2 = ((q[:, None, :] - q[None, :, :]) ** 2).sum(-1)
    i, j = np.nonzero(np.triu(d2 <= c.range**2, 1))
    label = f"communication (range {c.range:g})"
    lines = LineCollection(list(np.stack([q[i], q[j]], axis=1)), colors="0.25", linewidths=0.5,
                           alpha=0.45, zorder=2, label=label)  # fmt: skip
    ax.add_collection(lines)
    return lines


def _compose(fig: Figure, result: Result, task: int | None = None, **kw) -> Figure:
    """Trajectories (left: one panel per task, or only ``task``) beside cost, mode raster and
    (M > 1) task membership (right)."""
    M = result.task_cost.shape[1]
    multi = M > 1
    aerial = result.altitudes is not None
    panels = list(range(M)) if task is None else [_check_task(result, task)]
    rows = [2.2, 1.0, 1.0] if multi else [2.0, 1.0]
    if aerial:
        rows.append(1.4)
    n = min(result.positions.shape[1], 60)
    height = max(6.0, 4.2 + 0.1 * n * (len(rows) - 1), 5.0 * len(panels))
    fig.set_size_inches(14.0 if len(panels) == 1 else 15.0, min(height, 16.0))
    gs = fig.add_gridspec(len(rows), 2, width_ratios=[1.0, 1.05], height_ratios=rows)
    left = gs[:, 0].subgridspec(len(panels), 1)
    for row, k in enumerate(panels):
        ax_tr = fig.add_subplot(left[row, 0])
        art = plot_trajectories(result, ax_tr, task=k, **kw)
        plot_communication_graph(result, ax_tr)
        draw_ground_footprints(result, ax_tr)
        if art["background"] is not None:
            fig.colorbar(
                art["background"],
                ax=ax_tr,
                shrink=0.75,
                pad=0.02,
                label=art["background"].get_label(),
            )
    ax_cost = fig.add_subplot(gs[0, 1])
    plot_cost(result, ax_cost, log="auto")
    right = [ax_cost, fig.add_subplot(gs[1, 1], sharex=ax_cost)]
    plot_modes(result, right[1])
    if multi:
        right.append(fig.add_subplot(gs[2, 1], sharex=ax_cost))
        plot_membership(result, right[2])
    if aerial:
        right.append(fig.add_subplot(gs[len(rows) - 1, 1], sharex=ax_cost))
        plot_altitudes(result, right[-1])
    for a in right[:-1]:  # one time axis, at the bottom
        a.set_xlabel("")
        a.tick_params(labelbottom=False)
    return fig


def figure_for(result: Result, **kw) -> Figure:
    """The composite figure without pyplot (no global state: for saving in scripts)."""
    from matplotlib.figure import Figure

    return _compose(Figure(layout="constrained"), result, **kw)


def plot_result(result: Result, ax: Axes | None = None, **kw):
    """With ``ax``: the trajectories on it (returns the artists, see
    :func:`plot_trajectories`). Without: a new pyplot figure with trajectories, cost and
    mode raster (+ task membership when there are several tasks); returns the figure."""
    if ax is not None:
        return plot_trajectories(result, ax, **kw)
    plt = _pyplot()
    return _compose(plt.figure(layout="constrained"), result, **kw)


# ------------------------------------------------------------------ saving
def render_png(fig: Figure, path: str | Path, dpi: int = _DPI) -> None:
    """Draw ``fig`` as PNG into ``path`` (whatever its suffix)."""
    fig.savefig(path, format="png", dpi=dpi, facecolor="white")


def save_figure(fig: Figure, path: str | Path, dpi: int = _DPI) -> Path:
    """Save ``fig`` atomically; the format follows the suffix of ``path`` (default PNG)."""
    from .rundir import write_atomic

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    return write_atomic(path, lambda p: fig.savefig(p, format=fmt, dpi=dpi, facecolor="white"))


__all__ = [
    "MAX_TRACKS",
    "MAX_TRACK_POINTS",
    "figure_for",
    "legend_handles",
    "plot_communication_graph",
    "plot_cost",
    "plot_error_surface",
    "plot_membership",
    "plot_modes",
    "plot_result",
    "plot_trajectories",
    "render_png",
    "save_figure",
]
