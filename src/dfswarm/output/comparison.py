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


def comparison_figure(results: Mapping[str, Result], title: str = "") -> Figure:
    """Every law's cost J against time (top), and each law's final configuration below."""
    from .plot import _pyplot, plot_trajectories

    plt = _pyplot()
    n = len(results)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(4.0 * cols, 3.2 + 3.6 * rows), layout="constrained")
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=[0.9] + [1.0] * rows)
    ax = fig.add_subplot(grid[0, :])
    import numpy as np

    costs = np.concatenate([r.cost for r in results.values()])
    floor = 1e-12  # a cost of exactly 0 (every target met) is drawn at the floor
    log = costs.max() > 100 * max(costs.min(), floor)
    for i, (law, res) in enumerate(results.items()):
        ax.plot(res.time, np.maximum(res.cost, floor) if log else res.cost,
                color=f"C{i}", lw=1.8, label=law)  # fmt: skip
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mission cost J" + (f" (floored at {floor:g})" if log else ""))
    ax.set_title(title or "cost against time", loc="left")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    for i, (law, res) in enumerate(results.items()):
        sub = fig.add_subplot(grid[1 + i // cols, i % cols])
        plot_trajectories(res, sub, background="desired", legend=False)
        sub.set_title(f"{law}: J = {res.cost[-1]:.3g}", fontsize="medium")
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
