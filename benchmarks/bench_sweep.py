"""A sweep of 40 short runs: serially in this process, then on a LocalCluster of two worker
processes (``dfswarm.sweep``), measured in the same run. Prints both times and their ratio.

    python benchmarks/bench_sweep.py [--runs 40] [--duration 10] [--repeat 3] [--json]

Serial: the same runs (``run_one``) one after another in this process, after a warm-up run.
Sweep: the ``sweep()`` call (every run, the summaries, the table and the plot) on a
LocalCluster of two single-threaded worker processes, started once (its start, with the
workers' first imports, is printed apart). The two alternate ``--repeat`` times, so that both
meet the same moments of a shared machine's load. Printed too: the load average and the
cores each side actually obtained (CPU seconds of the runs per wall second): on a shared
machine other processes take cores away from the workers, and a ratio measured while the
sweep got no more cores than the serial loop says nothing about Dask.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

SWEEP = """
base = "fig4a"
duration = {duration}
[parameters]
controller.law = ["switching", "lloyd"]
"agents[0].positions" = {{random = 5}}
seed = {{range = {seeds}}}
"""


def _serial(docs, sw) -> tuple[float, float]:
    """(wall, CPU) seconds of every run, one after another in this process."""
    from dfswarm.apps.sweep import run_one

    t0, c0 = time.perf_counter(), time.process_time()
    for doc in docs:
        rec = run_one(doc, str(sw.base), str(sw.base.parent), sw.duration)
        assert rec["status"] == "ok", rec
    return time.perf_counter() - t0, time.process_time() - c0


def _on_cluster(f: Path, out: Path, address: str, n: int) -> tuple[float, float]:
    """(wall, CPU of the runs) seconds of ``sweep()`` on the running cluster."""
    from dfswarm.apps.sweep import sweep

    t0 = time.perf_counter()
    res = sweep(f, out, scheduler=address)
    wall = time.perf_counter() - t0
    assert res["failed"] == 0 and res["ran"] == n, res
    return wall, sum(json.loads(p.read_text())["cpu_s"] for p in (out / "runs").glob("*.json"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40, help="runs (even: two laws x seeds)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="serial/sweep pairs, alternated")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from distributed import Client

    from dfswarm.apps.sweep import local_cluster, run_one
    from dfswarm.apps.sweep_spec import load_sweep, scenario_doc

    pairs = []
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "bench.toml"
        f.write_text(SWEEP.format(duration=args.duration, seeds=args.runs // 2))
        sw = load_sweep(f)
        docs = [scenario_doc(sw, p) for p in sw.runs]
        run_one(docs[0], str(sw.base), str(sw.base.parent), 0.5)  # warm-up: kernels, imports
        t0 = time.perf_counter()
        cluster = local_cluster(args.workers)
        with cluster, Client(cluster) as client:
            client.run(run_one, docs[0], str(sw.base), str(sw.base.parent), 0.5)
            start = time.perf_counter() - t0
            for i in range(args.repeat):
                load = os.getloadavg()[0]
                serial, serial_cpu = _serial(docs, sw)
                par, par_cpu = _on_cluster(f, Path(tmp) / f"out{i}", cluster.scheduler_address,
                                           len(docs))  # fmt: skip
                pairs.append({
                    "load_average": round(load, 2),
                    "serial_s": round(serial, 2),
                    "sweep_s": round(par, 2),
                    "ratio": round(par / serial, 3),
                    # CPU seconds per wall second: the cores each side actually got
                    "serial_cores": round(serial_cpu / serial, 2),
                    "sweep_cores": round(par_cpu / par, 2),
                })  # fmt: skip
    ratios = sorted(p["ratio"] for p in pairs)
    out = {
        "runs": len(docs),
        "workers": args.workers,
        "cpus": os.cpu_count(),
        "cluster_start_s": round(start, 2),
        "pairs": pairs,
        "median_ratio": ratios[len(ratios) // 2],
        "best_ratio": ratios[0],
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{out['runs']} runs, {args.workers} workers, {out['cpus']} CPUs; cluster start "
          f"{out['cluster_start_s']} s (once)")  # fmt: skip
    for p in pairs:
        print(f"  load {p['load_average']:5.2f}: serial {p['serial_s']:6.2f} s "
              f"({p['serial_cores']} cores), sweep {p['sweep_s']:6.2f} s "
              f"({p['sweep_cores']} cores), ratio {p['ratio']}")  # fmt: skip
    print(f"median ratio {out['median_ratio']}, best {out['best_ratio']} (target <= 0.6)")


if __name__ == "__main__":
    main()
