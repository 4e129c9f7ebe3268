"""The animation against the simulation it shows, in one process (issue 23: at most 2x).

    python benchmarks/bench_animation.py [--scenario example] [--repeat 3] [--json]

Each repeat simulates the scenario (``simulate``) and then encodes its GIF (``animate``, 150
frames, as ``dfswarm run --animate gif`` does), timing both by wall clock and by the process's
CPU time; matplotlib and the compiled kernels are loaded and warmed before the first repeat
(the figure of the run is drawn first, as ``dfswarm run`` does). On a shared machine the CPU
times are the steadier measure; report the ratio of the same repeat, the processor and the
load average. Run it with ``PYTHONPATH=<an older src>`` to time an older animation the same
way (its ``animate(result, path)`` has the same call).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from dfswarm.apps.bench_table import processor_name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="example")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import dfswarm as dfs
    from dfswarm.output.animate import animate
    from dfswarm.output.io import write_result_files

    sc = dfs.load_scenario(args.scenario)
    out = Path(tempfile.mkdtemp(prefix="bench_animation."))
    write_result_files(dfs.simulate(sc), out)  # warm: kernels compiled, matplotlib loaded
    rows = []
    for _ in range(args.repeat):
        w, c = time.perf_counter(), time.process_time()
        res = dfs.simulate(sc)
        sim = (time.perf_counter() - w, time.process_time() - c)
        w, c = time.perf_counter(), time.process_time()
        animate(res, out / "animation.gif")
        anim = (time.perf_counter() - w, time.process_time() - c)
        rows.append({"sim_wall": sim[0], "sim_cpu": sim[1], "anim_wall": anim[0],
                     "anim_cpu": anim[1], "ratio_wall": anim[0] / sim[0],
                     "ratio_cpu": anim[1] / sim[1]})  # fmt: skip
    info = {"scenario": args.scenario, "processor": processor_name(),
            "cpus": os.cpu_count(), "load_average": os.getloadavg(), "repeats": rows,
            "median_ratio_cpu": statistics.median(r["ratio_cpu"] for r in rows),
            "median_ratio_wall": statistics.median(r["ratio_wall"] for r in rows)}  # fmt: skip
    if args.json:
        print(json.dumps(info, indent=1))
        return
    for r in rows:
        print(f"simulation {r['sim_wall']:.2f} s ({r['sim_cpu']:.2f} s CPU), animation "
              f"{r['anim_wall']:.2f} s ({r['anim_cpu']:.2f} s CPU): "
              f"{r['ratio_wall']:.2f}x wall, {r['ratio_cpu']:.2f}x CPU")  # fmt: skip
    print(f"median: {info['median_ratio_wall']:.2f}x wall, {info['median_ratio_cpu']:.2f}x CPU "
          f"(load average {info['load_average'][0]:.1f}, {info['cpus']} CPUs)")  # fmt: skip


if __name__ == "__main__":
    main()
