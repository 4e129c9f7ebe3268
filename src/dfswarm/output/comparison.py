"""The figure and tables of a side-by-side comparison of laws on one mission."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .metrics import METRICS, UNITS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim.result import Result

HEADERS = {
    "final_cost": "final J",
    "locational_cost": "H",
    "coverage": "demand covered",
    "time_to_90": "t 90% [s]",
    "path_length": "path/agent [m]",
    "min_separation": "min sep. [m]",
    "wall_time_s": "wall [s]",
}


def _cell(key: str, v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if key == "coverage":
        return f"{100 * v:.1f} %"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    return f"{v:.3g}"


def markdown_table(rows: Sequence[Mapping[str, Any]], title: str = "") -> str:
    """One row per law, one column per metric (see :data:`dfswarm.output.metrics.METRICS`)."""
    head = "| law | " + " | ".join(HEADERS[k] for k in METRICS) + " |"
    rule = "|---|" + "---:|" * len(METRICS)
    lines = [f"### {title}", ""] if title else []
    lines += [head, rule]
    for r in rows:
        lines.append(f"| {r['law']} | " + " | ".join(_cell(k, r[k]) for k in METRICS) + " |")
    return "\n".join(lines) + "\n"


def json_table(rows: Sequence[Mapping[str, Any]], mission: str) -> str:
    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    doc = {"mission": mission, "units": UNITS,
           "rows": [{k: clean(v) for k, v in r.items()} for r in rows]}  # fmt: skip
    return json.dumps(doc, indent=2) + "\n"


# Laws get dark colours, each with its own line style and marker, so that they never look
# like the agents (bright tab10/tab20 colours, numbered) in the panels below.
LAW_STYLES = (
    ("#000000", "-", "o"),
    ("#8c510a", "--", "s"),
    ("#35978f", "-.", "^"),
    ("#762a83", ":", "D"),
    ("#b2182b", (0, (5, 1.5, 1, 1.5, 1, 1.5)), "v"),
    ("#4d4d4d", (0, (8, 2)), "P"),
)


_SYMBOLS = {"o": "○", "s": "□", "^": "△", "D": "◇", "v": "▽", "P": "+"}  # in panel titles


def law_style(i: int) -> dict[str, Any]:
    """The ``i``-th law's colour, line style and marker (repeating past six laws)."""
    colour, ls, marker = LAW_STYLES[i % len(LAW_STYLES)]
    return {"color": colour, "ls": ls, "marker": marker}


def comparison_figure(results: Mapping[str, Result], title: str = "") -> Figure:
    """Every law's cost J against time (top), and each law's final configuration below (its
    frame and title in the law's colour and marker; the agents numbered in their own colours,
    as in figure.png); one legend for the markers of the panels."""
    from matplotlib.lines import Line2D

    from .plot import _pyplot, legend_handles, plot_trajectories
    from .plot_base import MAX_NUMBERED
    from .text import printable

    plt = _pyplot()
    n = len(results)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(4.0 * cols, 3.6 + 3.6 * rows), layout="constrained")
    grid = fig.add_gridspec(rows + 2, cols, height_ratios=[0.9] + [1.0] * rows + [0.12])
    ax = fig.add_subplot(grid[0, :])
    import numpy as np

    costs = np.concatenate([r.cost for r in results.values()])
    floor = 1e-12  # a cost of exactly 0 (every target met) is drawn at the floor
    log = costs.max() > 100 * max(costs.min(), floor)
    for i, (law, res) in enumerate(results.items()):
        style = law_style(i)
        every = max(1, len(res.time) // 8)
        ax.plot(res.time, np.maximum(res.cost, floor) if log else res.cost, lw=1.8, ms=5,
                markevery=(i * every // max(n, 1), every), mfc="white", label=law,
                **style)  # fmt: skip
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mission cost J" + (f" (floored at {floor:g})" if log else ""))
    ax.set_title(printable(title) or "cost against time", loc="left")
    ax.grid(True, alpha=0.3)
    ax.legend(title="law", fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    handles: dict[str, Any] = {}
    for i, (law, res) in enumerate(results.items()):
        sub = fig.add_subplot(grid[1 + i // cols, i % cols])
        art = plot_trajectories(res, sub, background="desired", legend=False)
        for h in legend_handles(res, art):
            handles.setdefault(h.get_label(), h)
        style = law_style(i)
        for spine in sub.spines.values():
            spine.set_edgecolor(style["color"])
            spine.set_linewidth(2.0)
        mark = _SYMBOLS.get(style["marker"], "")
        sub.set_title(f"{mark} {law}: J = {res.cost[-1]:.3g}".strip(), fontsize="medium",
                      color=style["color"], fontweight="bold")  # fmt: skip
    numbered = max(r.positions.shape[1] for r in results.values()) <= MAX_NUMBERED
    track = "agent i (colour, number)" if numbered else "agent track (its colour)"
    handles[track] = Line2D([], [], color="C0", lw=1.6, marker="o", mfc="white")
    ax_key = fig.add_subplot(grid[-1, :])
    ax_key.axis("off")
    key = "panels: each agent in its own colour" + (", numbered at its start" if numbered else "")
    ax_key.legend(handles=list(handles.values()), labels=list(handles), loc="center",
                  ncol=min(len(handles), 4), fontsize="small", frameon=False,
                  title=key)  # fmt: skip
    return fig


def write_comparison(
    directory: Path, rows: Sequence[Mapping[str, Any]], results: Mapping[str, Result], mission: str
) -> list[Path]:
    """comparison.md, comparison.json and comparison.png in ``directory``, each atomically."""
    from .io import write_atomic
    from .plot import save_figure

    directory.mkdir(parents=True, exist_ok=True)
    md = markdown_table(rows, mission)
    js = json_table(rows, mission)
    out = [
        write_atomic(directory / "comparison.md", lambda p: p.write_text(md)),
        write_atomic(directory / "comparison.json", lambda p: p.write_text(js)),
    ]
    fig = comparison_figure(results, mission)
    out.append(save_figure(fig, directory / "comparison.png"))
    _pyplot_close(fig)
    return out


def _pyplot_close(fig) -> None:
    from .plot import _pyplot

    _pyplot().close(fig)
