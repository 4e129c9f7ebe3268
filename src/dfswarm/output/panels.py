"""The time panels of a run's figure: the cost against time, agents × time rasters of the
control mode and of task membership, and the final error surface."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..sim.laws import GRADIENT, POTENTIAL
from ..sim.state import Mode, Status
from .plot_base import _MODE_CATS, MAX_NUMBERED, _axes, _check_task, _colour, _extent

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from mpl_toolkits.mplot3d import Axes3D

    from ..sim.result import Result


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
        extent=(t0, t1, -0.5, n - 0.5),
        cmap=cmap,
        norm=norm,
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("agent")
    from matplotlib.ticker import MaxNLocator

    if n <= MAX_NUMBERED:  # every row named, in its agent's colour on the tracks
        ax.set_yticks(range(n))
        ax.tick_params(axis="y", labelsize="small" if n > 12 else "medium")
        for i, tick in enumerate(ax.get_yticklabels()):
            tick.set_color(_colour(i, n))
            tick.set_fontweight("bold")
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
    codes[result.mode == Mode.EXTERNAL] = 4
    codes[result.mode == Mode.BASELINE] = 5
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
    labels: list[str] = []
    colours: list[Any] = []  # names and RGBA tuples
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
        ax3 = cast("Axes3D", ax)
        art = ax3.plot_surface(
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
        ax3.set_zlabel("E")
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
