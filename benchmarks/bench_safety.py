"""The safety filter's share of a simulation step at 1,000 agents (target: ≤ 25 %).

1,000 agents start in a 32 × 32 block 1.2 apart (min_separation 1.0, so every lattice
neighbour is within the filter's reach) and rush for 40 targets and a disk region they would
all like to sit on, past two keep-out zones. In the same run it times the step with the filter
(and the filter alone, inside it) and without it, in two phases: the start (the block sets
off) and later (the crowd has reached the targets and presses on them).

    python benchmarks/bench_safety.py            # ~2 min on 2 shared cores
    python benchmarks/bench_safety.py --quick    # fewer steps
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import dfswarm as dfs
from dfswarm.core.footprints import GaussianFootprint
from dfswarm.core.grid import Grid
from dfswarm.core.tasks import DiskRegion, Target, Task
from dfswarm.core.zones import DiskZone, PolygonZone
from dfswarm.sim.safety import SafetyConfig, SafetyFilter


def scenario(n_side: int = 32) -> dfs.Scenario:
    grid = Grid(((-40.0, 40.0), (-40.0, 40.0)), 0.2)  # 400² cells
    fp = GaussianFootprint(1.0, 1.0, 2.0)
    xs = -38.0 + 1.2 * np.arange(n_side)
    start = np.array([(x, y) for x in xs for y in xs + 19.4])  # y in [-18.6, 18.6]
    rng = np.random.default_rng(0)
    targets = [Target(fp, (float(x), float(y))) for x, y in rng.uniform(12, 36, (40, 2)) - (0, 24)]
    task = Task("task", targets, [DiskRegion((24.0, 24.0), 6.0, 1.0)])
    group = dfs.AgentGroup(positions=start, footprints=fp, max_speed=1.0)
    ell = np.array([[0, 10], [8, 10], [8, 30], [4, 30], [4, 14], [0, 14.0]])  # an L
    zones = (DiskZone((5.0, 0.0), 4.0), PolygonZone(ell))
    return dfs.Scenario(grid, [group], [task], dt=0.05, duration=1e4,
                        safety=SafetyConfig(min_separation=1.0, zones=zones))  # fmt: skip


class Timed(SafetyFilter):
    """The filter, timing itself."""

    def __init__(self, config) -> None:
        super().__init__(config)
        self.seconds: list[float] = []
        self.agents: list[int] = []

    def __call__(self, sim, state, u):
        t0 = time.perf_counter()
        out = super().__call__(sim, state, u)
        self.seconds.append(time.perf_counter() - t0)
        self.agents.append(self.qp_agents)
        return out


def phase(sim, state, steps: int, timed: Timed | None):
    wall = []
    for _ in range(steps):
        t0 = time.perf_counter()
        state, _ = sim.step(state)
        wall.append(time.perf_counter() - t0)
    return state, np.array(wall)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one CPU, less noise
    measure, travel = (10, 150) if args.quick else (30, 500)
    sc = scenario()
    out = {"agents": sc.n_agents, "grid": list(sc.grid.shape), "phases": {}}
    timed = Timed(sc.safety)
    with_f = dfs.Simulator(sc, safety=timed)
    without = dfs.Simulator(sc, safety=lambda sim, state, u: u)
    s_with, s_without = with_f.reset(), without.reset()
    with_f.step(s_with), without.step(s_without)  # JIT warm-up
    for name, skip in (("start", 0), ("crowded", travel)):
        if skip:  # the filtered swarm travels on; the unfiltered one is timed from the same state
            s_with, _ = phase(with_f, s_with, skip, None)
        s_without = s_with
        timed.seconds.clear(), timed.agents.clear()
        s_with2, wall_with = phase(with_f, s_with, measure, timed)
        _, wall_without = phase(without, s_without, measure, None)
        f = np.array(timed.seconds)
        pos = s_with2.positions
        d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        out["phases"][name] = {
            "t_s": float(s_with.time),
            "step_with_filter_ms": 1e3 * float(np.median(wall_with)),
            "step_without_filter_ms": 1e3 * float(np.median(wall_without)),
            "filter_ms": 1e3 * float(np.median(f)),
            "filter_share": float(np.median(f / wall_with)),
            "filter_share_max": float(np.max(f / wall_with)),
            "qp_agents_median": int(np.median(timed.agents)),
            "smallest_distance": float(d.min()),
        }
        s_with = s_with2
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"{out['agents']} agents, grid {out['grid'][0]}×{out['grid'][1]}, one CPU")
    for name, r in out["phases"].items():
        print(
            f"  {name:8s} (t = {r['t_s']:5.1f} s): step {r['step_with_filter_ms']:.1f} ms with "
            f"the filter, {r['step_without_filter_ms']:.1f} ms without; filter "
            f"{r['filter_ms']:.1f} ms = {100 * r['filter_share']:.1f} % of the step (max "
            f"{100 * r['filter_share_max']:.1f} %), {r['qp_agents_median']} agents in the QP; "
            f"smallest distance {r['smallest_distance']:.4f}"
        )


if __name__ == "__main__":
    main()
