"""The paper's figures, drawn in its manner: trajectories over footprints (D* shaded, each
agent's DF at the start and at the end, tracks solid in gradient mode and dashed in
potential-field mode), cost curves, the final error surface, and the cost comparisons of
Figures 3 and 7. Used by :func:`dfswarm.reproduce.reproduce`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sim.laws import POTENTIAL
from .measures import agent_footprint, target_positions

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..sim.result import Result

_LAW_LABEL = {"gradient": "gradient law", "potential": "potential-field law",
              "switching": "switching law"}  # fmt: skip


def _draw_mission(ax: Axes, result: Result) -> None:
    """Trajectories over footprints, as in the paper: D* shaded red, each agent's DF at the
    start (dotted) and at the end (filled), tracks solid in gradient mode and dashed on the
    potential field."""
    import matplotlib as mpl
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    sc = result.scenario
    g = sc.grid
    (x0, x1), (y0, y1) = g.bounds
    D = np.asarray(result.final_desired[0])
    ax.imshow(np.ma.masked_less_equal(D.T, 1e-3), origin="lower", extent=(x0, x1, y0, y1),
              cmap="Reds", vmin=0.0, vmax=1.4 * max(D.max(), 1e-12), alpha=0.85,
              interpolation="bilinear", zorder=0)  # fmt: skip
    X, Y = g.mesh()
    ax.contour(X, Y, D, levels=[1e-3], colors="#b22222", linewidths=1.0, zorder=1)
    for w in target_positions(result):
        ax.plot(*w, marker="x", color="#7f0000", ms=7, mew=1.8, ls="none", zorder=5)

    pos, mode = result.positions, result.mode
    n = pos.shape[1]
    cmap = mpl.colormaps["tab10"]
    for a in range(n):
        c = cmap(a % 10)
        R = agent_footprint(result, a).support
        xy = pos[:, a]
        ax.add_patch(Circle(xy[0], R, fill=False, ec=c, lw=0.9, ls=":", zorder=2))
        ax.add_patch(Circle(xy[-1], R, fc=(*c[:3], 0.18), ec=c, lw=1.2, zorder=2))
        # split the track where the agent's mode changes (the switch point belongs to both)
        m = mode[:, a]
        cuts = np.flatnonzero(np.diff(m) != 0) + 1
        for s, e in zip(np.r_[0, cuts], np.r_[cuts, len(m)], strict=True):
            ls = "--" if m[s] == POTENTIAL else "-"
            ax.plot(xy[s : e + 1, 0], xy[s : e + 1, 1], color=c, lw=1.7, ls=ls, zorder=4)
        ax.plot(*xy[0], marker="o", ms=6, mfc="white", mec=c, mew=1.6, zorder=6)
        ax.plot(*xy[-1], marker="s", ms=5, mfc=c, mec="black", mew=0.6, zorder=6)
        ax.annotate(str(a), xy[0], xytext=(5, 5), textcoords="offset points", color=c,
                    fontsize=9, fontweight="bold", zorder=7)  # fmt: skip
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    handles = [
        Line2D([], [], color="0.2", lw=1.7, label="gradient mode"),
        Line2D([], [], color="0.2", lw=1.7, ls="--", label="potential-field mode"),
        Line2D([], [], marker="o", ls="none", mfc="white", mec="0.2", label="start (DF dotted)"),
        Line2D([], [], marker="s", ls="none", mfc="0.5", mec="black", label="end (DF filled)"),
    ]
    if len(target_positions(result)):
        handles.append(Line2D([], [], marker="x", ls="none", color="#7f0000", mew=1.8,
                              label="target"))  # fmt: skip
    ax.legend(handles=handles, loc="lower right", fontsize=7.5, framealpha=0.85)


def _draw_costs(ax: Axes, curves: list[tuple[str, Result, dict]], log: bool = True) -> None:
    for label, res, style in curves:
        J = np.maximum(res.cost, 1e-12) if log else res.cost
        ax.plot(res.time, J, label=label, **{"lw": 1.8, **style})
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cost J")
    ax.grid(True, which="major", alpha=0.3)
    ax.set_xlim(0, max(float(res.time[-1]) for _, res, _ in curves))
    if len(curves) > 1:
        ax.legend(fontsize=8)


def _draw_error(ax, result: Result) -> None:
    E = np.asarray(result.final_error[0])
    X, Y = result.scenario.grid.mesh()
    Ep = np.maximum(E, 0.0)  # the paper shows what is still missing
    ax.plot_surface(X, Y, Ep, cmap="viridis", vmin=0.0, vmax=max(Ep.max(), 1e-12), linewidth=0,
                    antialiased=True, rcount=140, ccount=140)  # fmt: skip
    ax.set_zlim(0, max(1.0, float(Ep.max())))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("max(0, E)")
    ax.view_init(elev=32, azim=-60)
    ax.set_title(f"final task error (max E = {E.max():.2f})", fontsize=10)


def scenario_figure(name: str, result: Result) -> Figure:
    """One scenario in the paper's manner: trajectories over footprints beside the cost (and,
    for Figures 5 and 6, the final error surface)."""
    from matplotlib.figure import Figure

    surface = name in ("fig5", "fig6")
    fig = Figure(figsize=(12.5, 6.2) if surface else (11.5, 5.6), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0], height_ratios=[1.0, 1.25 if surface
                          else 1.0])  # fmt: skip
    ax = fig.add_subplot(gs[:, 0])
    _draw_mission(ax, result)
    ax.set_title(f"{name}: {_LAW_LABEL.get(result.law, result.law)}")
    if surface:
        _draw_costs(fig.add_subplot(gs[0, 1]), [("J", result, {"color": "black"})], log=False)
        _draw_error(fig.add_subplot(gs[1, 1], projection="3d"), result)
    else:
        cax = fig.add_subplot(gs[:, 1])
        _draw_costs(cax, [("J", result, {"color": "black"})], log=False)
        cax.set_box_aspect(0.8)
    fig.axes[1].set_title(f"cost: {result.cost[0]:.3g} → {result.cost[-1]:.3g}", fontsize=10)
    return fig


def comparison_figure(name: str, results: Mapping[str, Result]) -> Figure:
    """Figure 3 (the laws of Fig. 2) or Figure 7 (Example 2) as cost curves."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.add_subplot()
    curves: list[tuple[str, Result, dict[str, Any]]]
    if name == "fig3":
        curves = [
            ("2a gradient (good start)", results["fig2a"], {"color": "C0"}),
            ("2b gradient (far agent)", results["fig2b"], {"color": "C3"}),
            ("2c potential field", results["fig2c"], {"color": "C2", "ls": "-."}),
            ("2d switching", results["fig2d"], {"color": "black", "ls": "--"}),
        ]
        _draw_costs(ax, curves, log=False)
        ax.set_title("Figure 3: cost of the three laws on the Fig. 2 mission")
    else:
        curves = [
            ("fig5 potential field", results["fig5"], {"color": "C0"}),
            ("fig6 switching", results["fig6"], {"color": "black", "ls": "--"}),
        ]
        _draw_costs(ax, curves, log=False)
        ax.set_title("Figure 7: cost comparison (Example 2)")
        # the end of the run, enlarged: the gap is small next to the initial cost
        ins = ax.inset_axes((0.42, 0.5, 0.54, 0.38))
        for _, res, style in curves:
            keep = res.time >= 0.5 * res.time[-1]
            ins.plot(res.time[keep], res.cost[keep], lw=1.6, **style)
        ins.set_title("second half, enlarged", fontsize=8)
        ins.tick_params(labelsize=7)
        ins.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower center")
    ax.set_ylim(bottom=0)
    return fig
