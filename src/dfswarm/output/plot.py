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

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sim.laws import GRADIENT, POTENTIAL
from ..sim.state import Status

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sim.result import Result

# Categories of the mode raster: the control mode of active agents, else the agent's status.
_MODE_CATS = (
    ("not yet joined", "#ffffff"),
    ("gradient", "#2a9d8f"),
    ("potential field", "#e9c46a"),
    ("lost", "#4d4d4d"),
)
_TRACK_CMAP = "tab10"
_DPI = 130
MAX_TRACKS = 500  # a huge swarm: this many tracks drawn (evenly chosen), every agent's end
MAX_TRACK_POINTS = 400  # samples per drawn track
MAX_CONTOUR_CELLS = 1000  # per axis, for the D* outline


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


def _extent(result: Result) -> list[float]:
    (x0, x1), (y0, y1) = result.scenario.grid.bounds
    return [x0, x1, y0, y1]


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
    way. Tracks start at a circle and end at a square, or at a cross for a lost agent; moving
    targets' paths are dashed; an agent that turned has an arrow for its final heading.
    Returns the artists by kind (a dict of lists).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch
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
        (s,) = ax.plot(*first, marker="o", ms=6, mfc="white", mec=c, mew=1.6, zorder=5)
        # a lost agent's cross stays on top: it is the one thing not to miss
        end = (
            {"marker": "X", "ms": 9, "mfc": c, "mec": "black", "mew": 0.8, "zorder": 7}
            if lost[a]
            else {"marker": "s", "ms": 6, "mfc": c, "mec": "black", "mew": 0.6, "zorder": 6}
        )
        (e,) = ax.plot(*last, ls="none", **end)
        artists["starts"].append(s)
        artists["ends"].append(e)
        th = result.headings[ok, a]
        if oriented[a]:  # its DF turns with it: show where it faces at the end
            arrow = ax.annotate(
                "",
                xy=last + 0.06 * span * np.array([np.cos(th[-1]), np.sin(th[-1])]),
                xytext=last,
                arrowprops={"arrowstyle": "-|>", "color": c, "lw": 1.6, "shrinkA": 0},
                zorder=6,
            )
            arrow.arrow_patch.set_path_effects([withStroke(linewidth=3.2, foreground="white")])
            artists["headings"].append(arrow)

    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    name = f" — task {result.task_names[task]}" if len(result.task_names) > 1 else ""
    ax.set_title(f"{sc.name}: trajectories ({result.law}){name}")
    if legend:
        handles = [
            Line2D([], [], marker="o", ls="none", mfc="white", mec="0.2", label="start"),
            Line2D([], [], marker="s", ls="none", mfc="0.5", mec="black", label="end"),
        ]
        if lost.any():
            handles.append(
                Line2D([], [], marker="X", ls="none", mfc="0.5", mec="black", ms=8, label="lost")
            )
        if artists["targets"]:
            handles.append(
                Line2D([], [], marker="x", ls="none", color="black", mew=2, label="target")
            )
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


def _swarm_ends(ax: Axes, pos: np.ndarray, lost: np.ndarray, artists: dict) -> None:
    """Every agent's final position as one scatter (lost agents as crosses on top)."""
    seen = ~np.isnan(pos[:, :, 0])
    idx = np.where(seen.any(axis=0), len(pos) - 1 - np.argmax(seen[::-1], axis=0), 0)
    last = pos[idx, np.arange(pos.shape[1])]
    ok = seen.any(axis=0)
    for mask, style in (
        (ok & ~lost, {"marker": "s", "ms": 2.5, "mfc": "0.25", "mec": "none", "zorder": 6}),
        (ok & lost, {"marker": "X", "ms": 5, "mfc": "black", "mec": "none", "zorder": 7}),
    ):
        if mask.any():
            artists["ends"].append(ax.plot(last[mask, 0], last[mask, 1], ls="none", **style)[0])


def _draw_zones(ax: Axes, scenario) -> list:
    """The keep-out zones of ``[[obstacles]]`` (grey, hatched)."""
    from matplotlib.patches import Circle, Polygon

    cfg = getattr(scenario, "safety", None)
    out = []
    for z in cfg.zones if cfg is not None else ():
        style = {"fc": "0.35", "ec": "black", "hatch": "//", "alpha": 0.6, "zorder": 3.5}
        if hasattr(z, "radius"):
            patch = Circle(z.center, z.radius, **style)
        else:
            patch = Polygon(np.asarray(z.vertices), closed=True, **style)
        ax.add_patch(patch)
        out.append(patch)
    return out


# ------------------------------------------------------------------ cost
def _event_lines(result: Result, ax: Axes) -> list:
    t_end = float(result.time[-1]) if len(result.time) else 0.0
    times = sorted({float(e.time) for e in result.scenario.events if 0 < e.time <= t_end})
    lines = []
    for i, t in enumerate(times):
        lines.append(ax.axvline(t, color="0.45", ls=":", lw=1.0, label="event" if i == 0 else None))
    return lines


def plot_cost(
    result: Result,
    ax: Axes | None = None,
    per_task: bool = True,
    log: bool | str = False,
) -> list:
    """The mission cost J (and, with several tasks, each J_k) against time.

    ``log``: True for a logarithmic axis, ``"auto"`` when the cost spans over two decades.
    """
    ax = _axes(ax)
    t, J = result.time, result.cost
    lines = [ax.plot(t, J, color="black", lw=2.0, label="J (mission)")[0]]
    M = result.task_cost.shape[1]
    if per_task and M > 1:
        for k, name in enumerate(result.task_names):
            lines += ax.plot(
                t,
                result.task_cost[:, k],
                lw=1.3,
                color=f"C{k}",
                label=f"J_{k} {name} (w={result.scenario.tasks[k].weight:g})",
            )
    lines += _event_lines(result, ax)
    if log == "auto":
        pos = J[J > 0]
        log = pos.size > 1 and pos.max() / max(pos.min(), 1e-300) > 100.0
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cost")
    ax.set_title(f"mission cost J: {J[0]:.4g} → {J[-1]:.4g}", loc="left")
    if len(t) > 1:
        ax.set_xlim(t[0], t[-1])
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")
    return lines


# ------------------------------------------------------------------ rasters
def _raster(ax: Axes, result: Result, codes: np.ndarray, colours: list, labels: list[str]):
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    t = result.time
    t0, t1 = (float(t[0]), float(t[-1])) if len(t) > 1 else (0.0, 1.0)
    n = codes.shape[1]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(colours) + 1) - 0.5, len(colours))
    im = ax.imshow(
        codes.T,
        origin="lower",
        aspect="auto",
        interpolation="nearest",
        extent=[t0, t1, -0.5, n - 0.5],
        cmap=cmap,
        norm=norm,
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("agent")
    from matplotlib.ticker import MaxNLocator

    if n <= 6:
        ax.set_yticks(range(n))
    else:
        ax.yaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
    present = np.unique(codes)
    handles = [Patch(fc=colours[c], ec="0.4", lw=0.5, label=labels[c]) for c in present]
    # legend in a row above the axes, so that the rasters keep the cost plot's width
    ax.legend(
        handles=handles,
        loc="lower right",
        bbox_to_anchor=(1.0, 1.0),
        ncol=len(handles),
        fontsize="small",
        frameon=False,
        borderaxespad=0.2,
        handlelength=1.2,
        columnspacing=1.0,
    )
    return im


def plot_modes(result: Result, ax: Axes | None = None):
    """Agents × time, coloured by control mode (gradient / potential) or status."""
    ax = _axes(ax)
    codes = np.zeros(result.mode.shape, dtype=int)
    codes[result.mode == GRADIENT] = 1
    codes[result.mode == POTENTIAL] = 2
    codes[result.status == Status.LOST] = 3
    colours = [c for _, c in _MODE_CATS]
    im = _raster(ax, result, codes, colours, [n for n, _ in _MODE_CATS])
    ax.set_title("control mode", loc="left")
    return im


def plot_membership(result: Result, ax: Axes | None = None):
    """Agents × time, coloured by the set of tasks each agent serves."""
    import matplotlib as mpl

    ax = _axes(ax)
    mem = np.asarray(result.membership, dtype=bool)
    bits = (mem * (1 << np.arange(mem.shape[2]))).sum(axis=2)
    combos = np.unique(bits)
    codes = np.searchsorted(combos, bits)
    names = result.task_names
    labels, colours = [], []
    tab = mpl.colormaps["tab10"]
    extra = len(names)  # one task: its colour (as in the cost plot); several: the next ones
    for b in combos:
        served = [k for k in range(len(names)) if b >> k & 1]
        labels.append(" + ".join(names[k] for k in served) if served else "none")
        if not served:
            colours.append("#eeeeee")
        elif len(served) == 1:
            colours.append(tab(served[0] % 10))
        else:
            colours.append(tab(extra % 10))
            extra += 1
    im = _raster(ax, result, codes, colours, labels)
    ax.set_title("tasks served", loc="left")
    return im


# ------------------------------------------------------------------ error surface
def plot_error_surface(result: Result, ax: Axes | None = None, task: int = 0):
    """The final task error E = D* − D: a 3-D surface on a 3-D axes (the default), else an
    image (red: still wanted, blue: over-covered) with the E = 0 contour."""
    ax = _axes(ax, projection="3d")
    task = _check_task(result, task)
    E = np.asarray(result.final_error[task])
    X, Y = result.scenario.grid.mesh()
    lim = float(np.max(np.abs(E))) or 1.0
    title = f"final error E = D* − D ({result.task_names[task]})"
    if getattr(ax, "name", "") == "3d":
        art = ax.plot_surface(
            X,
            Y,
            E,
            cmap="RdBu_r",
            vmin=-lim,
            vmax=lim,
            linewidth=0,
            antialiased=True,
            rcount=min(120, E.shape[0]),
            ccount=min(120, E.shape[1]),
        )
        ax.set_zlabel("E")
    else:
        art = ax.imshow(
            E.T,
            origin="lower",
            extent=_extent(result),
            cmap="RdBu_r",
            vmin=-lim,
            vmax=lim,
            interpolation="bilinear",
        )
        if min(E.shape) > 1 and E.min() < 0 < E.max():
            ax.contour(X, Y, E, levels=[0.0], colors="0.2", linewidths=0.8)
        ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title)
    return art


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
    lines = LineCollection(np.stack([q[i], q[j]], axis=1), colors="0.25", linewidths=0.5,
                           alpha=0.45, zorder=2, label=label)  # fmt: skip
    ax.add_collection(lines)
    return lines


def _compose(fig: Figure, result: Result, task: int | None = None, **kw) -> Figure:
    """Trajectories (left: one panel per task, or only ``task``) beside cost, mode raster and
    (M > 1) task membership (right)."""
    M = result.task_cost.shape[1]
    multi = M > 1
    panels = list(range(M)) if task is None else [_check_task(result, task)]
    rows = [2.2, 1.0, 1.0] if multi else [2.0, 1.0]
    n = min(result.positions.shape[1], 60)
    height = max(6.0, 4.2 + 0.1 * n * (len(rows) - 1), 5.0 * len(panels))
    fig.set_size_inches(14.0 if len(panels) == 1 else 15.0, min(height, 16.0))
    gs = fig.add_gridspec(len(rows), 2, width_ratios=[1.0, 1.05], height_ratios=rows)
    left = gs[:, 0].subgridspec(len(panels), 1)
    for row, k in enumerate(panels):
        ax_tr = fig.add_subplot(left[row, 0])
        art = plot_trajectories(result, ax_tr, task=k, **kw)
        plot_communication_graph(result, ax_tr)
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
    from .io import write_atomic

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    return write_atomic(path, lambda p: fig.savefig(p, format=fmt, dpi=dpi, facecolor="white"))
