"""A sweep of 40 short runs: serially in this process, then on a LocalCluster of two worker
processes (``dfswarm.sweep``), measured in the same run. Prints both times and their ratio.

    python benchmarks/bench_sweep.py [--runs 40] [--duration 20] [--workers 2] [--json]

Three times: serial (the same runs, ``run_one``, one after another in this process, after one
warm-up run), the start of a LocalCluster of two single-threaded worker processes with their
first imports (numba loads the kernels from its cache), and the ``sweep()`` call on that
cluster (every run, the summaries, the table and the plot). The ratios are printed with and
without the start. So are the load average and the cores each side actually obtained (CPU
seconds of the runs per wall second): on a shared machine other processes take cores away
from the workers, and a ratio measured while the sweep got no more cores than the serial
loop says nothing about Dask.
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40, help="runs (even: two laws x seeds)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from dfswarm.apps.sweep import run_one, sweep
    from dfswarm.apps.sweep_spec import load_sweep, scenario_doc

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "bench.toml"
        f.write_text(SWEEP.format(duration=args.duration, seeds=args.runs // 2))
        sw = load_sweep(f)
        docs = [scenario_doc(sw, p) for p in sw.runs]
        run_one(docs[0], str(sw.base), str(sw.base.parent), 0.5)  # warm-up: kernels, imports
        t0, c0 = time.perf_counter(), time.process_time()
        for doc in docs:
            rec = run_one(doc, str(sw.base), str(sw.base.parent), sw.duration)
            assert rec["status"] == "ok", rec
        serial = time.perf_counter() - t0
        serial_cpu = time.process_time() - c0
        from distributed import Client

        from dfswarm.apps.sweep import local_cluster

        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        cluster = local_cluster(args.workers)
        with cluster, Client(cluster) as client:
            client.run(run_one, docs[0], str(sw.base), str(sw.base.parent), 0.5)
            start = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = sweep(f, Path(tmp) / "out", scheduler=cluster.scheduler_address)
            parallel = time.perf_counter() - t0
        assert res["failed"] == 0 and res["ran"] == len(docs)
        runs = [json.loads(p.read_text()) for p in (Path(tmp) / "out" / "runs").glob("*.json")]
        sweep_cpu = sum(r["cpu_s"] for r in runs)
    out = {
        "runs": len(docs),
        "workers": args.workers,
        "cpus": os.cpu_count(),
        "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "serial_s": round(serial, 2),
        "cluster_start_s": round(start, 2),
        "sweep_s": round(parallel, 2),
        "ratio": round(parallel / serial, 3),
        "ratio_with_start": round((parallel + start) / serial, 3),
        # CPU seconds per wall second: the cores each side actually got on a shared machine
        "serial_cores": round(serial_cpu / serial, 2),
        "sweep_cores": round(sweep_cpu / parallel, 2),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['runs']} runs: serial {out['serial_s']} s; on {args.workers} workers "
            f"{out['sweep_s']} s (+ {out['cluster_start_s']} s cluster start); ratio "
            f"{out['ratio']} ({out['ratio_with_start']} with the start; target <= 0.6); "
            f"load average {out['load_average'][0]} -> {out['load_average'][1]} "
            f"on {out['cpus']} CPUs; cores obtained: serial {out['serial_cores']}, "
            f"sweep {out['sweep_cores']}"
        )


if __name__ == "__main__":
    main()
