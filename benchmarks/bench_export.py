"""Time ``dfswarm export`` (every format) on the bundled ``survey`` run and on a 100-agent,
10,000-step georeferenced run; print each format's wall time (the median of ``--repeats``
exports of the same run directory) and the size of what it wrote (the bag's above all).

    python benchmarks/bench_export.py [--repeats 3] [--big-repeats 1] [--json out.json]

The runs are simulated first (not timed here); the export reads them back from their run
directories, as ``dfswarm export`` does. Needs ``pip install -e ".[geo]"``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import dfswarm as dfs
from dfswarm.apps.bench_table import processor_name
from dfswarm.mission.load import scenario_from_dict
from dfswarm.output.export import FORMATS, export_run


def big_mission(n: int = 100, steps: int = 10_000) -> dict:
    """n drones from a 10 x 10 block towards 20 targets, on a local tangent plane (origin)."""
    side = int(np.ceil(np.sqrt(n)))
    starts = [[-400.0 + 15.0 * (i % side), -400.0 + 15.0 * (i // side)] for i in range(n)]
    rng = np.random.default_rng(0)
    targets = rng.uniform(-350.0, 450.0, (20, 2)).round(1).tolist()
    dt = 0.1
    return {
        "name": "export100",
        "domain": {"origin": [43.72, 10.40], "bounds": [[-500.0, 500.0], [-500.0, 500.0]],
                   "spacing": 10.0},
        "footprints": {"cam": {"shape": "gaussian", "sigma": 30.0, "radius": 60.0}},
        "agents": [{"footprint": "cam", "positions": starts, "max_speed": 8.0,
                    "export": {"altitude": 40.0, "tolerance": 2.0}}],
        "targets": [{"footprint": "cam", "positions": targets}],
        "controller": {"neighborhood": 120.0, "cruise_speed": 6.0, "alpha": 0.1, "beta": 1e5},
        "simulation": {"dt": dt, "duration": steps * dt},
    }  # fmt: skip


def sizes(folder: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in folder.rglob("*"):
        if p.is_file():
            key = p.relative_to(folder).parts[0]
            out[key] = out.get(key, 0) + p.stat().st_size
    return out


def bench(run_dir: Path, repeats: int) -> dict:
    times: dict[str, list[float]] = {f: [] for f in FORMATS}
    for i in range(repeats):
        out, manifest = export_run(run_dir, FORMATS, run_dir.parent / f"export{i}")
        for f, entry in manifest["formats"].items():
            times[f].append(entry["wall_time_s"])
    return {
        "wall_time_s": {f: statistics.median(v) for f, v in times.items()},
        "spread_s": {f: [min(v), max(v)] for f, v in times.items()},
        "bytes": sizes(out),
        "messages": manifest["formats"]["ros2bag"]["files"][0]["topics"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="exports of the survey run")
    ap.add_argument("--big-repeats", type=int, default=1, help="exports of the 100-agent run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    results = {"processor": processor_name(), "cores": os.cpu_count(),
               "load_before": os.getloadavg(), "cases": {}}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        big = scenario_from_dict(big_mission())
        for name, sc in (("survey", dfs.load_scenario("survey")), ("100 agents", big)):
            t0 = time.perf_counter()
            res = dfs.simulate(sc)
            sim_s = time.perf_counter() - t0
            run_dir = Path(tmp) / name.split()[0] / "run"
            res.save(run_dir, figure=False)
            case = bench(run_dir, a.repeats if name == "survey" else a.big_repeats)
            case.update(agents=int(res.positions.shape[1]), samples=len(res.time), sim_s=sim_s)
            results["cases"][name] = case
            print(f"{name}: {case['agents']} agents, {case['samples']} samples "
                  f"(simulated in {sim_s:.1f} s)")  # fmt: skip
            for f in FORMATS:
                lo, hi = case["spread_s"][f]
                print(f"  {f:8s} {case['wall_time_s'][f]:8.2f} s  (min {lo:.2f}, max {hi:.2f})")
            print("  written: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in
                                            sorted(case["bytes"].items())))  # fmt: skip
    results["load_after"] = os.getloadavg()
    print(f"load average before {results['load_before']}, after {results['load_after']}")
    if a.json:
        a.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
