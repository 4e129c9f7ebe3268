"""The README's speed table, made from a ``dfswarm bench --json`` result (``docs/bench.json``)
so that the table is what the benchmark measured, never typed by hand:
``python scripts/speed_table.py`` prints it, and a test checks that the README holds it."""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

LAWS = {"gradient": "gradient", "potential": "potential field", "switching": "switching"}
BEGIN = "<!-- speed table: python scripts/speed_table.py (from docs/bench.json) -->"
END = "<!-- end of speed table -->"


def processor_name() -> str:
    """The processor's model name (Linux's /proc/cpuinfo), else what Python's platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown processor"


def _s(x: float | None) -> str:
    if x is None:
        return "–"
    return f"{x * 1e3:.3g} ms" if x < 1 else f"{x:.3g} s"


def case_label(r: dict[str, Any]) -> str:
    """A case's row title: what mission it is, in words."""
    n, law = r["n_agents"], LAWS.get(r["law"], r["law"])
    grid = f"{r['grid'][0]}²" if r["grid"][0] == r["grid"][1] else "×".join(map(str, r["grid"]))
    if r["kind"] == "coverage":
        return f"CoverageControl's world, {n} robots, {law}"
    what = f"{n:,} agents, {grid}"
    if r["kind"] == "footprint":
        what += f", {r['footprint']} footprints"
    if r["kind"] == "full demand":
        return f"full demand, {what}, {law} (E > 0 on {100 * r['demand_cells']:.0f} %)"
    if n <= 5:
        what = "paper scale, " + what
    return f"{what}, {law}"


def speed_table(res: dict[str, Any]) -> str:
    """The README's paragraph and table for one ``dfswarm bench`` result."""
    m, th = res["machine"], res["threads"]
    load = m.get("load_average_at_start") or [float("nan")]
    head = (
        f"Measured by one `dfswarm bench` run (the whole run in `docs/bench.json`) on **{m['cpu']}"
        f", {m['logical_cpus']} logical CPUs**, load average {load[0]:.1f} at its start, Python "
        f"{m['python']}, NumPy {m['numpy']}, SciPy {m['scipy']}, Numba {m['numba']}. "
        "*1 core* and *all cores*: a `Simulator.step` (median); *simulate()*: the mission run "
        "by `simulate()` on one core, per step, with recording (× the same steps by "
        "`Simulator.step`); *dense*: every agent over every cell in plain NumPy."
    )
    rows = [
        f"| case | 1 core | {th} cores | simulate() per step | dense step | ratio "
        "| agent·cell/s (1 core) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in res["cases"]:
        cores = _s(r.get("all_s")) + (f" ({r['speedup']:.2f}×)" if r.get("speedup") else "")
        sim = _s(r.get("sim_s")) + (f" ({r['sim_ratio']:.2f}×)" if r.get("sim_ratio") else "")
        dense = _s(r["dense_s"]) if r.get("dense_s") else "skipped"
        ratio = f"{r['ratio']:.0f}×" if r.get("ratio") else "–"
        rows.append(
            f"| {case_label(r)} | {_s(r['fast_s'])} | {cores} | {sim} | {dense} | {ratio} "
            f"| {r['updates_per_s']:.2g} |"
        )
    return "\n".join([BEGIN, head, "", *rows, "", _after(res), END]) + "\n"


def _after(res: dict[str, Any]) -> str:
    """The sentences under the table: Figure 4a, the first run, the potential field's error."""
    out = []
    if fig := res.get("fig4a"):
        out.append(
            f"The Figure 4a simulation ({fig['steps']} steps) takes **{fig['wall_s']:.2f} s** on "
            "one core."
        )
    first = res.get("first_run") or {}
    if "first run (empty cache)" in first:
        out.append(
            "The first `dfswarm run fig4a` in a fresh process with an empty compilation cache "
            f"(figure drawn) takes {first['first run (empty cache)']:.1f} s, the second "
            f"{first.get('second run (cache filled)', float('nan')):.1f} s."
        )
    acc = res.get("pf_accuracy") or {}
    if acc:
        errs = ", ".join(f"{v['max_rel_err']:.1e} ({k})" for k, v in acc.items())
        out.append(f"The potential field's largest error per agent against the direct sum: {errs}.")
    return " ".join(out)


def replace_in(text: str, table: str) -> str:
    """``text`` with the part between the table's markers replaced by ``table``."""
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < i:
        raise ValueError("the text has no speed table markers")
    return text[:i] + table + text[j + len(END) + 1 :]
