"""Onboard execution in real time: agent processes over Cyclone DDS on loopback.

Two measurements, each printed with the machine's load:

1. ``fig4a``: ``dfswarm fly fig4a`` (a world and five agent processes, 10 Hz) against
   ``dfswarm run fig4a`` (the simulator), the same duration: the cost J at the end and along
   the way (the simulation's J falls to ~1e-19 by 40 s, so the final values are compared as
   absolute numbers beside J(0), and J(t) at 5, 10, 20, 30 s as well).
2. 20 agents at 10 Hz: every agent's control period (wall-clock time between the starts of
   two ticks), p50 / p99 / max per agent and over all agents, against the nominal 100 ms.

    python benchmarks/bench_onboard.py                # both (about 2 minutes)
    python benchmarks/bench_onboard.py --only periods --agents 20 --duration 20

Needs ``pip install -e ".[onboard]"``. Runs on a DDS domain of its own (``--domain``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dfswarm.apps.bench_table import processor_name

SWARM20 = """
name = "swarm20"
description = "20 agents, 20 targets on a 200 x 200 grid (the onboard period benchmark)"
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.1
[footprints.sensor]
shape = "gaussian"
sigma = 0.8
radius = 1.6
[[agents]]
footprint = "sensor"
positions = {agents}
[[targets]]
footprint = "sensor"
positions = {targets}
[controller]
law = "switching"
[simulation]
dt = 0.05
duration = {duration}
"""


def load() -> str:
    la = os.getloadavg()
    return f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} on {os.cpu_count()} cores"


def cpu() -> str:
    return processor_name()


def dfswarm(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "dfswarm", *args], check=True, capture_output=True, text=True, **kw
    )


def fig4a(domain: int, work: Path) -> dict:
    import xarray as xr

    dfswarm("run", "fig4a", "--out", str(work / "sim"), "--no-figure", "-q")
    print(f"fig4a: the simulation ran ({load()}); now five agent processes, 40 s real time")
    before = load()
    dfswarm(
        "fly",
        "fig4a",
        "--out",
        str(work / "fly"),
        "--no-figure",
        "--domain",
        str(domain),
        "--namespace",
        "bench4a",
        "--agent-stats",
        str(work / "st4a"),
    )
    after = load()
    out = {"load_before": before, "load_after": after}
    curves = {}
    for name in ("sim", "fly"):
        with xr.open_dataset(work / name / "trajectory.nc", engine="scipy") as ds:
            curves[name] = (ds["time"].values, ds["cost"].values)
    t_sim, j_sim = curves["sim"]
    t_fly, j_fly = curves["fly"]
    out["J0"] = float(j_sim[0])
    out["J_final_sim"], out["J_final_fly"] = float(j_sim[-1]), float(j_fly[-1])
    for t in (5.0, 10.0, 20.0, 25.0, 30.0, 35.0):
        out[f"J({t:g})_sim"] = float(np.interp(t, t_sim, j_sim))
        out[f"J({t:g})_fly"] = float(np.interp(t, t_fly, j_fly))
    # when each run first gets below 1 % of J(0): the crossing of the far agent
    for name, (t, j) in curves.items():
        below = np.flatnonzero(j < 0.01 * j[0])
        out[f"t_below_1%_{name}"] = float(t[below[0]]) if below.size else None
    summ = json.loads((work / "fly" / "summary.json").read_text())
    out["late_world_steps"] = summ["onboard"]["late_steps"]
    out["periods"] = periods_of(work / "st4a")
    return out


def periods_of(stats_dir: Path) -> dict:
    rows = [json.loads(p.read_text()) for p in sorted(stats_dir.glob("agent_*.json"))]
    per = {r["agent"]: r for r in rows}
    p99 = [r["period_p99_s"] for r in rows if r["period_p99_s"] is not None]
    return {
        "agents": len(rows),
        "p50_median_s": float(np.median([r["period_p50_s"] for r in rows])),
        "p99_worst_s": float(max(p99)),
        "p99_median_s": float(np.median(p99)),
        "max_worst_s": float(max(r["period_max_s"] for r in rows)),
        "late_ticks_total": int(sum(r["late_ticks"] for r in rows)),
        "per_agent_p99_ms": {k: round(1e3 * r["period_p99_s"], 1) for k, r in per.items()},
        "agent_cpu_per_tick_ms_median": float(
            np.median([1e3 * r["cpu_ticking_s"] / max(r["ticks"], 1) for r in rows])
        ),
        # CPU one agent used per second of ticking (1.0 = a whole core)
        "agent_cpu_per_s_median": float(
            np.median([r["cpu_ticking_s"] / max(r["wall_ticking_s"], 1e-9) for r in rows])
        ),
    }


def swarm20(domain: int, work: Path, n: int, duration: float) -> dict:
    rng = np.random.default_rng(3)
    agents = rng.uniform(-9, 9, size=(n, 2)).round(2).tolist()
    targets = rng.uniform(-8, 8, size=(n, 2)).round(2).tolist()
    path = work / "swarm20.toml"
    path.write_text(SWARM20.format(agents=agents, targets=targets, duration=duration))
    print(f"periods: {n} agents at 10 Hz for {duration:g} s ({load()})")
    before = load()
    t = time.perf_counter()
    dfswarm(
        "fly",
        str(path),
        "--out",
        str(work / "fly20"),
        "--no-figure",
        "--max-age",  # a starved tick must not lose the agent: periods over the whole run
        "5",
        "--domain",
        str(domain),
        "--namespace",
        "bench20",
        "--agent-stats",
        str(work / "st20"),
    )
    wall = time.perf_counter() - t
    out = {"load_before": before, "load_after": load(), "wall_s": wall}
    out.update(periods_of(work / "st20"))
    summ = json.loads((work / "fly20" / "summary.json").read_text())
    out["late_world_steps"] = summ["onboard"]["late_steps"]
    out["world_cpu_s"] = summ["onboard"]["cpu_s"]
    out["lost_silent"] = summ["onboard"]["lost_silent"]
    out["nominal_s"] = 0.1
    out["p99_within_1.5x"] = out["p99_worst_s"] <= 0.15
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", choices=["fig4a", "periods"], default=None)
    ap.add_argument("--agents", type=int, default=20)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--domain", type=int, default=200)
    ap.add_argument("--json", type=Path, default=None, help="Also write the results here.")
    a = ap.parse_args()
    print(f"processor: {cpu()}; {load()}")
    res: dict = {"processor": cpu()}
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        if a.only in (None, "fig4a"):
            res["fig4a"] = fig4a(a.domain, work)
            print(json.dumps(res["fig4a"], indent=2))
        if a.only in (None, "periods"):
            res["periods"] = swarm20(a.domain, work, a.agents, a.duration)
            print(json.dumps(res["periods"], indent=2))
    if a.json is not None:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
