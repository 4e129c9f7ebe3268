"""Throughput of the learning environments (needs ``dfswarm[rl]``).

    python benchmarks/bench_envs.py [--quick] [--json]

For 5 agents on 100 × 100 cells (Fig. 4a re-gridded) and 100 agents on 200 × 200 cells (a
seeded random mission), measured in one run on the same states:

* ``simulator``: ``Simulator.step`` + ``evaluate`` alone, under the same velocity commands —
  what any driver pays;
* ``parallel env`` / ``team env``: a whole ``ParallelSwarmEnv.step`` / ``SwarmEnv.step``;
* ``observation``: the time ``Observer.observe`` takes inside the parallel env's steps
  (medians over a second run of them), and its parts: patches of E and D*, neighbours, the
  sensed integrals (the descent and C_i^R pass, and the potential-field pull, which the
  switching law also computes for the agents in potential-field mode).

Then several missions stepped together: a plain loop over 4 ``SwarmEnv`` against Gymnasium's
``AsyncVectorEnv`` (one process per mission). The Simulator itself is not batched, so a
"vectorised" form can only be processes; whether they pay depends on the free cores.
Medians of repeated steps after a warm-up; compare ratios from the same run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import dfswarm as dfs
from dfswarm.envs import ParallelSwarmEnv, SwarmEnv


def crowd(n: int = 100, cells: int = 200, seed: int = 0) -> dfs.Scenario:
    """n agents and n targets placed at random (seeded) on [-10, 10]², cells × cells."""
    rng = np.random.default_rng(seed)
    fp = dfs.GaussianFootprint(amplitude=1.0, sigma=0.5, radius=1.0)
    targets = [dfs.Target(fp, tuple(p)) for p in rng.uniform(-9, 9, (n, 2))]
    return dfs.Scenario(
        grid=dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 20.0 / cells),
        agents=[dfs.AgentGroup(rng.uniform(-9, 9, (n, 2)), fp)],
        tasks=[dfs.Task("task", targets=targets)],
        law=dfs.SwitchingLaw(neighborhood=1.0),
        duration=1e4,
        name=f"crowd{n}",
    )


def cases() -> dict[str, dfs.Scenario]:
    return {"5 agents, 100 x 100": dfs.load_scenario("fig4a"),
            "100 agents, 200 x 200": crowd()}  # fmt: skip


def _median(fn, steps: int) -> tuple[float, float, float]:
    ts = []
    for _ in range(steps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts), max(ts)


def bench_case(sc: dfs.Scenario, steps: int, spacing: float | None) -> dict[str, float]:
    rng = np.random.default_rng(1)
    par = ParallelSwarmEnv(sc, spacing=spacing, duration=1e4)
    team = SwarmEnv(sc, spacing=spacing, duration=1e4)
    m = par.mission
    n = m.n
    acts = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(steps + 5)]
    out: dict[str, float] = {"agents": n, "cells": m.sim.grid.size}

    # the simulator alone, driven with the same commands
    sim = m.sim
    it = iter(acts)
    st = [sim.reset()]

    def sim_step():
        st[0], _ = sim.step(st[0], command=np.asarray(next(it), float))
        sim.evaluate(st[0])

    for _ in range(5):
        sim_step()
    out["simulator"] = _median(sim_step, steps)[0]

    par.reset()
    it = iter(acts)

    def par_step():
        a = next(it)
        par.step({name: a[i] for i, name in enumerate(par.agents)})

    for _ in range(5):
        par_step()
    out["parallel env"] = _median(par_step, steps)[0]

    team.reset()
    it = iter(acts)
    for _ in range(5):
        team.step(next(it))
    out["team env"] = _median(lambda: team.step(next(it)), steps)[0]

    # the observation and its parts, timed inside the parallel env's own steps
    ob = m.observer
    ob.timings = {}
    it = iter(acts)
    wall = _median(par_step, steps)[0]
    parts = {k: np.array(v) for k, v in ob.timings.items()}
    ob.timings = None
    out["observation"] = float(np.median(sum(parts.values())))
    for k, v in parts.items():
        out["  " + k] = float(np.median(v))
    out["observation share of env step"] = out["observation"] / wall
    return out


def bench_vector(sc: dfs.Scenario, spacing: float | None, copies: int, steps: int):
    """Seconds per step of `copies` missions: a loop of envs, and AsyncVectorEnv."""
    from gymnasium.vector import AsyncVectorEnv

    envs = [SwarmEnv(sc, spacing=spacing, duration=1e4) for _ in range(copies)]
    n = envs[0].mission.n
    a = np.zeros((n, 2), np.float32)
    for e in envs:
        e.reset()

    def loop():
        for e in envs:
            e.step(a)

    for _ in range(3):
        loop()
    t_loop = _median(loop, steps)[0]
    vec = AsyncVectorEnv([lambda: SwarmEnv(sc, spacing=spacing, duration=1e4)] * copies)
    vec.reset()
    batch = np.zeros((copies, n, 2), np.float32)
    for _ in range(3):
        vec.step(batch)
    t_vec = _median(lambda: vec.step(batch), steps)[0]
    vec.close()
    return t_loop, t_vec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    steps = 20 if args.quick else 100
    results = {}
    spacing = {"5 agents, 100 x 100": 0.2, "100 agents, 200 x 200": None}
    for name, sc in cases().items():
        results[name] = bench_case(sc, steps, spacing[name])
    sc5 = cases()["5 agents, 100 x 100"]
    t_loop, t_vec = bench_vector(sc5, 0.2, 4, max(10, steps // 4))
    results["4 missions of 5 agents"] = {"loop of 4 envs": t_loop, "AsyncVectorEnv": t_vec}
    if args.json:
        print(json.dumps(results, indent=2))
        return
    for name, r in results.items():
        print(f"\n{name}")
        for k, v in r.items():
            if k in ("agents", "cells"):
                continue
            if k.startswith("observation share"):
                print(f"  {k}: {v:.0%}")
                continue
            rate = "" if k.startswith((" ", "observation")) else f"{1.0 / v:10.0f} steps/s"
            print(f"  {k:22s} {v * 1e3:8.3f} ms {rate}")


if __name__ == "__main__":
    main()
