"""dfswarm's switching law on CoverageControl's own world beside CoverageControl's
``ClairvoyantCVT``, in one process, one core, per swarm size.

The world is :func:`dfswarm.mission.worlds.coverage_control_world` (1024² cells of 1 m, 32
Gaussian features, robots uniform in the square, 5 m/s, steps of 1 s); CoverageControl is given
the same features (it draws the map itself, in float32) and the same starts. dfswarm runs the
mission a user would write (:meth:`GaussianWorld.scenario` with ``law = "switching"`` at its
default settings) through ``simulate()`` (built, recorded, Result made: wall time per step)
and through ``Simulator.step`` (the same steps), in alternating pairs, as ``dfswarm bench``;
ClairvoyantCVT runs ``ComputeActions`` + ``StepActions`` per step (median). Printed per size:
the times, simulate()'s ratio to the step (the median of the pairs') and CoverageControl's
time over dfswarm's (through ``simulate()`` and through ``Simulator.step``).

CoverageControl needs PyTorch; this script does not install anything. Where it is missing it
says what to install and exits 0 (after timing dfswarm alone). To compare::

    pip install coverage-control torch torch_geometric   # CPU wheels are enough
    python benchmarks/bench_coverage_control.py [--sizes 32,128,512] [--steps 200] [--pairs 5]
        [--json out]

(CoverageControl imports ``torchvision`` and never uses it: a stub module is put in its place
when it is not installed, as ``benchmarks/bench_baselines.py`` does.)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before CoverageControl's OpenMP starts

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_baselines as bb
from dfswarm.apps.bench import time_simulate
from dfswarm.apps.bench_cases import coverage_case

INSTALL = "pip install coverage-control torch torch_geometric"


def dfswarm_times(robots: int, steps: int, seed: int, pairs: int = 5) -> dict[str, float]:
    """The mission through simulate() and the same steps by Simulator.step, per step, in
    ``pairs`` alternating pairs: ``dfswarm bench``'s own measurement
    (:func:`dfswarm.apps.bench.time_simulate`) on this world."""
    case = coverage_case(f"CC {robots}", "switching", robots, seed=seed)
    r = time_simulate(case, 0.0, 0.0, reps=pairs, max_reps=pairs, steps=steps)
    return {"simulate_s": r["sim_s"], "step_s": r["steploop_s"], "simulate_ratio": r["sim_ratio"],
            "pairs": r["sim_reps"]}  # fmt: skip


def clairvoyant_time(core, robots: int, steps: int, seed: int) -> float:
    """CoverageControl's ClairvoyantCVT on the same world and starts: median step."""
    world = bb.cc_default_world(robots, steps, seed)
    runner = bb.CoverageControlRunner(world, core, "ClairvoyantCVT")
    for _ in range(steps):
        t0 = time.perf_counter()
        runner.step()
        runner.wall.append(time.perf_counter() - t0)
    return statistics.median(runner.wall[1:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="32,128,512", help="robots per run, comma-separated")
    ap.add_argument("--steps", type=int, default=200, help="steps per run (the mission's 200)")
    ap.add_argument("--pairs", type=int, default=5, help="simulate() / Simulator.step pairs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core for both
    core, why = bb.coverage_control()
    if core is None:
        print(f"CoverageControl is not available: {why}.\nTo compare, install it with "
              f"`{INSTALL}` (CPU wheels are enough); timing dfswarm alone.")  # fmt: skip
    print(f"machine: {bb.machine()}")
    rows = []
    for n in (int(s) for s in a.sizes.split(",")):
        row: dict = {"robots": n, "steps": a.steps, **dfswarm_times(n, a.steps, a.seed, a.pairs)}
        if core is not None:
            cc = clairvoyant_time(core, n, a.steps, a.seed)
            row.update(clairvoyant_s=cc, speedup_simulate=cc / row["simulate_s"],
                       speedup_step=cc / row["step_s"])  # fmt: skip
        rows.append(row)
        text = (f"{n:5d} robots: dfswarm simulate() {row['simulate_s'] * 1e3:8.2f} ms/step, "
                f"Simulator.step {row['step_s'] * 1e3:8.2f} ms "
                f"({row['simulate_ratio']:.2f}× in pairs)")  # fmt: skip
        if core is not None:
            text += (f"; ClairvoyantCVT {row['clairvoyant_s'] * 1e3:8.2f} ms → "
                     f"{row['speedup_simulate']:.1f}× (simulate), {row['speedup_step']:.1f}× "
                     "(step)")  # fmt: skip
        print(text, flush=True)
    if a.json:
        out = {"machine": bb.machine(), "rows": rows, "coverage_control": core is not None}
        a.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
