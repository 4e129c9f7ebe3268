"""An altitude-aware step against the planar step of the same mission, in one process.

The altitude-aware mission is the bundled ``aerial`` example (four cameras) and a 32-camera
swarm over the same map, every camera starting at 2.5; its planar twin is the same file with
the camera replaced by its planar member at 2.5 (a disk of ground radius z·tan(fov/2), value
m(z)), shared by the group, and no altitudes. The aerial mission's climb rate is set to 1e-9,
so that its DFs stay those of the twin while every step still does all the altitude-aware
work; each step of the aerial run is timed, and the planar twin's step from the same poses
right after it (interleaved, so that the machine's load falls on both alike).

Reported: the median :meth:`Simulator.step` time of each (the first steps, which compile, left
out) and their ratio (the issue's target: at most 1.5). What the aerial step adds: binding
each agent's member at its altitude (the disks as one row group: one kernel call, one
parameter row per agent) and the compiled −∂J/∂z over each agent's window; a Gaussian planar
mission would also lose the incremental tile path, a disk mission has none to lose.
Measured 2026-12-22 on the 2-core development machine (load 0.8–1.6, three runs): 0.58 vs
0.43 ms (1.34–1.40×) for the 4 cameras, 1.56 vs 1.08 ms (1.45–1.47×) for 32, with the disks
bound as one row group (core/disk_rows.py); a run just before, with one kernel call per agent:
1.66× and 2.89×.

    python benchmarks/bench_aerial.py            # both worlds, 200 steps each
    python benchmarks/bench_aerial.py --steps 60 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

import dfswarm as dfs
from dfswarm.apps.bench_table import processor_name
from dfswarm.core.altitude import AltitudeFootprint


def planar_twin(sc: dfs.Scenario) -> dfs.Scenario:
    """The mission with each altitude DF frozen at its group's initial altitude (the groups
    here start level: one shared planar footprint per group, the planar mission's best case),
    without altitudes."""
    import dataclasses

    h = min(sc.grid.dx, sc.grid.dy)
    groups = []
    for g in sc.agents:
        z = float(g.altitudes[0])
        assert (g.altitudes == z).all(), "the twin needs a group that starts level"
        fps = {t: fp.member(z, h) if isinstance(fp, AltitudeFootprint) else fp
               for t, fp in g.task_footprints(sc.tasks[0].name).items()}  # fmt: skip
        groups.append(dataclasses.replace(g, footprints=fps, altitudes=None,
                                          altitude_limits=None))  # fmt: skip
    return dataclasses.replace(sc, agents=groups)


def swarm(n: int) -> dfs.Scenario:
    """``n`` cameras over the aerial example's map, launched in a grid around the centre."""
    import dataclasses

    sc = dfs.load_scenario("aerial")
    g = sc.agents[0]
    side = int(np.ceil(np.sqrt(n)))
    xs = np.linspace(-2.0, 2.0, side)
    pos = np.array([(x, y) for x in xs for y in xs])[:n]
    grp = dataclasses.replace(g, positions=pos, headings=np.zeros(n), altitudes=np.full(n, 2.5))
    return dataclasses.replace(sc, agents=[grp])


def crawling(sc: dfs.Scenario) -> dfs.Scenario:
    """The mission with a climb rate of 1e-9: the altitudes (and so the DFs) stay where the
    planar twin has them, while every step still does all the altitude-aware work."""
    import dataclasses

    groups = [dataclasses.replace(g, altitude_limits=dataclasses.replace(
        g.altitude_limits, max_climb_rate=1e-9)) for g in sc.agents]  # fmt: skip
    return dataclasses.replace(sc, agents=groups)


def bench(sc: dfs.Scenario, steps: int, warm: int = 5) -> dict:
    """Median step times at the same states: the aerial run's, and its planar twin put at
    the same poses (so that both laws see the same fields and take the same modes)."""
    aerial = dfs.Simulator(crawling(sc), threads=1)
    planar = dfs.Simulator(planar_twin(sc), threads=1)
    sa, sp0 = aerial.reset(), planar.reset()
    ta, tp = [], []
    for k in range(steps + warm):
        sp = sp0.replace(positions=np.array(sa.positions), headings=np.array(sa.headings))
        t0 = time.perf_counter()
        nxt, _ = aerial.step(sa)
        t1 = time.perf_counter()
        planar.step(sp)
        t2 = time.perf_counter()
        sa = nxt
        if k >= warm:
            ta.append(t1 - t0)
            tp.append(t2 - t1)
    ma, mp = statistics.median(ta), statistics.median(tp)
    return {"agents": sc.n_agents, "grid": list(sc.grid.shape), "steps": steps,
            "aerial_step_ms": 1e3 * ma, "planar_step_ms": 1e3 * mp, "ratio": ma / mp}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--json", help="write the numbers here")
    a = ap.parse_args()
    rows = {"aerial (bundled, 4 cameras)": bench(dfs.load_scenario("aerial"), a.steps),
            "32 cameras": bench(swarm(32), a.steps)}  # fmt: skip
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{processor_name()}, one thread, load {load:.2f}")
    for name, r in rows.items():
        print(
            f"{name:30s} grid {r['grid'][0]}×{r['grid'][1]}: aerial {r['aerial_step_ms']:.2f} ms,"
            f" planar {r['planar_step_ms']:.2f} ms per step, ratio {r['ratio']:.2f}"
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"load": load, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
