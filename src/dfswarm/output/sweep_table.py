"""A sweep's results: one table of every run (Parquet and CSV) and a metric-against-parameter
plot with the spread over the other parameters (seeds)."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .io import write_atomic
from .metrics import METRICS

EXTRA_HINT = "install the optional extra: pip install 'dfswarm[sweep]'"


def _columns(rows: Sequence[dict[str, Any]], params: Sequence[str]) -> list[str]:
    lead = ["id", *params, "status", "error"]
    rest = [k for k in (*METRICS, "run_time_s", "cpu_s") if any(k in r for r in rows)]
    return lead + rest


def write_table(directory: Path, rows: Sequence[dict[str, Any]], params: Sequence[str]) -> Path:
    """table.parquet and table.csv in ``directory`` (atomically); returns the Parquet path."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError(f"writing a sweep's table needs pyarrow ({EXTRA_HINT})") from None
    cols = _columns(rows, params)
    data = {c: [_cell(r.get(c)) for r in rows] for c in cols}
    table = pa.table({c: _array(pa, v) for c, v in data.items()})
    pq_path = write_atomic(directory / "table.parquet", lambda p: pq.write_table(table, p))

    def write_csv(p: Path) -> None:
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for i in range(len(rows)):
                w.writerow(["" if data[c][i] is None else data[c][i] for c in cols])

    write_atomic(directory / "table.csv", write_csv)
    return pq_path


def _cell(v: Any) -> Any:
    if isinstance(v, float) and math.isinf(v):
        return None
    return v


def _array(pa, values: list[Any]):
    """A column: numbers as float64 (None = missing), else strings."""
    if all(v is None or (isinstance(v, int | float) and not isinstance(v, bool)) for v in values):
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def plot_sweep(path: Path, rows: Sequence[dict[str, Any]], x: str, metric: str,
               params: Sequence[str]) -> Path | None:  # fmt: skip
    """``metric`` against parameter ``x``: the median over the runs that differ only in
    ``seed`` (one line per setting of the other parameters), their min–max band and every run
    as a dot."""
    import numpy as np

    from .plot import _pyplot, save_figure

    ok = [r for r in rows if r.get("status") == "ok" and r.get(metric) is not None]
    if not ok:
        return None
    # one line per setting of the other parameters that vary (not x, not the seed)
    others = [p for p in params if p not in (x, "seed") and len({str(r.get(p)) for r in ok}) > 1]
    lines: dict[tuple, dict[Any, list[float]]] = {}
    for r in ok:
        key = tuple(str(r.get(p)) for p in others)
        lines.setdefault(key, {}).setdefault(r[x], []).append(float(r[metric]))
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    numeric = all(isinstance(r[x], int | float) and not isinstance(r[x], bool) for r in ok)
    for i, (key, by_x) in enumerate(sorted(lines.items())):
        xs = sorted(by_x, key=lambda v: v if numeric else str(v))
        pos = xs if numeric else list(range(len(xs)))
        med = [float(np.median(by_x[v])) for v in xs]
        lo = [min(by_x[v]) for v in xs]
        hi = [max(by_x[v]) for v in xs]
        label = ", ".join(f"{p} = {k}" for p, k in zip(others, key, strict=True)) or "median"
        ax.plot(pos, med, "-o", color=f"C{i % 10}", label=label, ms=4)
        ax.fill_between(pos, lo, hi, color=f"C{i % 10}", alpha=0.2, lw=0)
        for p, v in zip(pos, xs, strict=True):
            ax.plot([p] * len(by_x[v]), by_x[v], ".", color=f"C{i % 10}", alpha=0.4, ms=3)
        if not numeric:
            ax.set_xticks(pos, [str(v) for v in xs])
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    n_seed = max(len(v) for by_x in lines.values() for v in by_x.values())
    ax.set_title(f"{metric} against {x} (band: min–max over {n_seed} runs)", loc="left",
                 fontsize="medium")  # fmt: skip
    ax.grid(True, alpha=0.3)
    if len(lines) > 1 or others:
        ax.legend(fontsize="small")
    out = save_figure(fig, path)
    plt.close(fig)
    return out
