"""``dfswarm comm-sweep``: what limited communication costs the mission, against its range.

For one scenario (by default the bundled ``relay``), run it with global knowledge and then with
``neighbors`` and ``gossip`` knowledge at each communication range, without loss and with 20 %
loss (the scenario's other communication settings — delay, period, max_age, seed — are kept);
report final cost / global final cost for each, and plot those ratios against the range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..sim.information import Communication

RANGES = (1.0, 2.0, 4.0, 8.0, math.inf)
LOSSES = (0.0, 0.2)
MODES = ("neighbors", "gossip")


def sweep(
    scenario: Any,
    ranges: Sequence[float] = RANGES,
    losses: Sequence[float] = LOSSES,
    modes: Sequence[str] = MODES,
    duration: float | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Final cost of every (mode, loss, range) run and of the global run, and their ratios."""
    from ..sim.simulate import simulate

    base = scenario.communication or Communication()
    glob = dataclasses.replace(scenario, communication=None)
    ref = float(simulate(glob, duration=duration).cost[-1])
    rows = []
    for mode in modes:
        for loss in losses:
            for r in ranges:
                comm = dataclasses.replace(base, knowledge=mode, range=float(r), loss=float(loss))
                res = simulate(dataclasses.replace(scenario, communication=comm), duration=duration)
                final = float(res.cost[-1])
                err = res.extra["estimate_error"][-1]
                row = {
                    "knowledge": mode,
                    "loss": float(loss),
                    "range": float(r),
                    "final_cost": final,
                    "ratio": final / ref if ref > 0 else math.nan,
                    "mean_estimate_error": float(err[err == err].mean()),
                    "bytes": float(res.extra["bytes"].sum()),
                }
                rows.append(row)
                if log is not None:
                    log(f"{mode:9s} loss {loss:.0%}  range {r:>4g}: final cost {final:.4g} "
                        f"({row['ratio']:.3g}x global)")  # fmt: skip
    return {"scenario": scenario.name, "global_final_cost": ref, "rows": rows}


def plot(result: dict[str, Any], path: str | Path) -> Path:
    """Final cost / global final cost against the range (∞ drawn at the right edge)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    finite = sorted({r["range"] for r in rows if math.isfinite(r["range"])})
    inf_x = (finite[-1] * 2.0) if finite else 1.0
    fig, ax = plt.subplots(figsize=(6.0, 4.0), dpi=120)
    styles = {"neighbors": "tab:orange", "gossip": "tab:blue"}
    for mode in sorted({r["knowledge"] for r in rows}):
        for loss in sorted({r["loss"] for r in rows}):
            sel = sorted((r for r in rows if r["knowledge"] == mode and r["loss"] == loss),
                         key=lambda r: r["range"])  # fmt: skip
            x = [r["range"] if math.isfinite(r["range"]) else inf_x for r in sel]
            ax.plot(x, [r["ratio"] for r in sel], marker="o", color=styles.get(mode),
                    linestyle="-" if loss == 0 else "--",
                    label=f"{mode}, {loss:.0%} loss")  # fmt: skip
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = [*finite, inf_x]
    ax.set_xticks(ticks, [f"{t:g}" for t in finite] + ["∞"])
    ax.set_xlabel("communication range")
    ax.set_ylabel("final cost / global final cost")
    ax.set_title(f"{result['scenario']}: global final cost {result['global_final_cost']:.3g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _ranges(text: str) -> list[float]:
    import click

    try:
        out = [math.inf if t.strip() in ("inf", "∞") else float(t) for t in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected numbers separated by commas (got {text!r})") from None
    if not out or any(not (r >= 0) for r in out):
        raise click.BadParameter(f"ranges must be >= 0 (got {text!r})")
    return out


def _command():
    import click

    from .common import check_duration, handled, load

    @click.command(name="comm-sweep")
    @click.argument("scenario", default="relay")
    @click.option("--out", "out", type=click.Path(path_type=Path), default=Path("comm_range.png"),
                  show_default=True, help="The plot to write.")  # fmt: skip
    @click.option("--ranges", default="1,2,4,8,inf", show_default=True, help="Ranges to run.")
    @click.option("--duration", type=click.FloatRange(min=0.0), default=None,
                  help="Override the simulated duration [s].")  # fmt: skip
    @click.option("--json", "json_out", type=click.Path(path_type=Path), default=None,
                  help="Also write the numbers as JSON.")  # fmt: skip
    @handled
    def comm_sweep(scenario: str, out: Path, ranges: str, duration, json_out) -> None:
        """Final cost / global final cost against the communication range (neighbors and
        gossip, with and without 20 % loss) for SCENARIO (default: the bundled relay)."""
        import json

        rr = _ranges(ranges)
        sc = load(scenario)
        if duration is not None:
            check_duration(duration, sc.dt)
        res = sweep(sc, rr, duration=duration, log=click.echo)
        plot(res, out)
        if json_out is not None:
            json_out.write_text(json.dumps(res, indent=1, allow_nan=True))
        click.echo(f"plot: {out}")

    return comm_sweep
