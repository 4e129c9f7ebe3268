"""What a footprint without a compiled kernel costs: the NumPy window path against the kernel.

The same truncated Gaussian DF twice: the built-in ``GaussianFootprint`` (its compiled kernel)
and a subclass that only delegates ``evaluate`` to it (so it has no kernel and the fast
backend evaluates it over each agent's window in NumPy, :mod:`dfswarm.core.window`). Both
runs give the same commands to rounding (checked here); the ratio of their step times is what
a user's own footprint pays before anyone compiles a kernel for it. One core, the median of
repeated steps after a warm-up, both cases in the same run.

    python benchmarks/bench_window.py            # 100 and 1,000 agents on 400² cells
"""

from __future__ import annotations

import json
import os
import statistics
import time

import numpy as np

import dfswarm as dfs


class NoKernelGaussian(dfs.GaussianFootprint):
    """The built-in Gaussian's values through its NumPy evaluate (no compiled kernel)."""

    def evaluate(self, ox, oy, heading=0.0):
        return super().evaluate(ox, oy, heading)


def scenario(fp: dfs.Footprint, n: int) -> dfs.Scenario:
    rng = np.random.default_rng(1)
    grid = dfs.Grid(((-40.0, 40.0), (-40.0, 40.0)), 0.2)  # 400² cells
    target = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    task = dfs.Task("t", [dfs.Target(target, tuple(p)) for p in rng.uniform(-35, 35, (n, 2))])
    group = dfs.AgentGroup(rng.uniform(-38, 38, (n, 2)), fp)
    return dfs.Scenario(grid, [group], [task], law=dfs.SwitchingLaw(), duration=10.0)


def time_steps(sc: dfs.Scenario, reps: int) -> tuple[list[float], np.ndarray]:
    sim = dfs.Simulator(sc, threads=1)
    state = sim.reset()
    state, info = sim.step(state)  # warm-up (compilation, caches)
    first = info.command.copy()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        state, _ = sim.step(state)
        times.append(time.perf_counter() - t0)
    return times, first


def main() -> None:
    out = {"cpu": os.uname().machine, "load": os.getloadavg()[0], "cases": []}
    for n, reps in ((100, 15), (1000, 5)):
        kernel, u_k = time_steps(scenario(dfs.GaussianFootprint(1.0, 1.0, 2.0), n), reps)
        window, u_w = time_steps(scenario(NoKernelGaussian(1.0, 1.0, 2.0), n), reps)
        gap = float(np.abs(u_k - u_w).max() / max(np.abs(u_k).max(), 1e-300))
        row = {"agents": n, "kernel_ms": 1e3 * statistics.median(kernel),
               "window_ms": 1e3 * statistics.median(window), "command_rel_gap": gap}  # fmt: skip
        row["ratio"] = row["window_ms"] / row["kernel_ms"]
        out["cases"].append(row)
        print(f"{n:5d} agents: kernel {row['kernel_ms']:8.1f} ms   window {row['window_ms']:8.1f}"
              f" ms   ×{row['ratio']:.1f}   commands agree to {gap:.1e}")  # fmt: skip
    print(json.dumps(out))


if __name__ == "__main__":
    main()
