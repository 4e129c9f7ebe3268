"""Environment steps per second of the batched environment (needs ``dfswarm[rl]``).

    python benchmarks/bench_vector.py [--quick] [--json out.json] [--plot out.png]

5-agent missions on 100 × 100 cells (Fig. 4a re-gridded to spacing 0.2, random starts and
targets from :class:`dfswarm.sim.batch.MissionGenerator`), switching law's gains, random
actions in the action space; a step is ``VectorSwarmEnv.step`` with its observations (one
env step = one mission advanced by one step). B = 1 … 4096 copies, beside the single
``SwarmEnv`` (one mission at a time) measured in the same run, and VMAS's ``discovery`` and
``simple_spread`` (1024 copies, 5 agents) when ``vmas`` is installed. Reported: env steps/s on
the wall clock and per CPU second of this process (the machine may be shared: the load
average before and after is printed), and each rate's ratio to the single env's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np

import dfswarm as dfs
from dfswarm.envs import SwarmEnv, VectorSwarmEnv

SIZES = (1, 4, 16, 64, 256, 1024, 4096)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def scenario() -> dfs.Scenario:
    sc = dfs.load_scenario("fig4a")
    return dataclasses.replace(sc, grid=dfs.Grid(sc.grid.bounds, 0.2))


def timed(fn, steps: int) -> tuple[float, float]:
    """(wall s, process CPU s) of ``steps`` calls after 2 warm-up calls."""
    for _ in range(2):
        fn()
    w, c = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fn()
    return time.perf_counter() - w, time.process_time() - c


def bench_single(steps: int) -> dict[str, float]:
    env = SwarmEnv(scenario())
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps + 2, 5, 2)).astype(np.float32)
    it = iter(acts)
    wall, cpu = timed(lambda: env.step(next(it)), steps)
    return {"B": 1, "wall": steps / wall, "cpu": steps / cpu}


def bench_batch(b: int, steps: int) -> dict[str, float]:
    env = VectorSwarmEnv(scenario(), b, seed=1)
    env.reset()
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, (b, 5, 2)).astype(np.float32) for _ in range(4)]
    k = [0]

    def step():
        env.step(acts[k[0] % 4])
        k[0] += 1

    wall, cpu = timed(step, steps)
    return {"B": b, "wall": b * steps / wall, "cpu": b * steps / cpu}


def bench_vmas(steps: int) -> dict[str, dict[str, float]] | str:
    try:
        import torch
        import vmas
    except ImportError as exc:
        return f"not installed ({exc.name})"
    out = {}
    for name in ("discovery", "simple_spread"):
        env = vmas.make_env(name, num_envs=1024, device="cpu", continuous_actions=True,
                            n_agents=5)  # fmt: skip
        env.reset()
        acts = [torch.zeros(1024, 2) for _ in range(5)]
        wall, cpu = timed(lambda env=env, acts=acts: env.step(acts), steps)
        out[name] = {"B": 1024, "wall": 1024 * steps / wall, "cpu": 1024 * steps / cpu}
    return out


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["batched"]
    bs = [r["B"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=120)
    ax.loglog(bs, [r["wall"] for r in rows], "o-", lw=2, label="VectorSwarmEnv, wall clock")
    ax.loglog(bs, [r["cpu"] for r in rows], "s--", lw=1.5, label="VectorSwarmEnv, per CPU second")
    single = res["single"]["wall"]
    ax.axhline(
        single, color="grey", ls=":", lw=1.5, label=f"SwarmEnv, one mission ({single:,.0f}/s)"
    )
    ax.axhline(30_000, color="tab:red", ls="-.", lw=1, label="target 30,000/s at B = 1024")
    vm = res.get("vmas")
    if isinstance(vm, dict):
        for name, r in vm.items():
            ax.plot([r["B"]], [r["wall"]], "*", ms=12, label=f"VMAS {name} (B = 1024)")
    ax.set_xlabel("missions stepped together, B")
    ax.set_ylabel("environment steps per second")
    ax.set_title("5 agents on 100 × 100 cells, observations included\n"
                 f"({res.get('processor', 'this machine')}, {res['cpus']} logical CPUs, load "
                 f"{res['load_before']} → {res['load_after']})",
                 fontsize=10)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, B up to 1024")
    ap.add_argument("--json", help="write the results to this JSON file")
    ap.add_argument("--plot", help="write the scaling plot to this PNG")
    args = ap.parse_args()
    from dfswarm.apps.bench_table import processor_name

    res: dict = {"load_before": load(), "cpus": os.cpu_count(), "processor": processor_name()}
    VectorSwarmEnv(scenario(), 2).reset()  # compile (or load) the kernels first
    res["single"] = bench_single(40 if args.quick else 200)
    sizes = [b for b in SIZES if not args.quick or b <= 1024]
    res["batched"] = []
    for b in sizes:
        steps = max(4, min(200, (20_000 if args.quick else 60_000) // b))
        r = bench_batch(b, steps)
        r["ratio to single"] = r["wall"] / res["single"]["wall"]
        res["batched"].append(r)
        print(f"B = {b:5d}: {r['wall']:10,.0f} env steps/s wall, {r['cpu']:10,.0f} per CPU s, "
              f"{r['ratio to single']:6.1f}× the single env", flush=True)  # fmt: skip
    res["vmas"] = bench_vmas(20)
    res["load_after"] = load()
    s = res["single"]
    print(f"single SwarmEnv: {s['wall']:,.0f} steps/s wall, {s['cpu']:,.0f} per CPU s")
    print(f"VMAS: {res['vmas']}")
    print(f"load average before {res['load_before']}, after {res['load_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    if args.plot:
        plot(res, args.plot)


if __name__ == "__main__":
    main()
