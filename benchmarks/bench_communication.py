"""Decentralised execution against global knowledge, in one run (issue 8).

The configuration is ``dfswarm bench``'s "1000 agents switching" case: 1,000 agents, the
paper's DF (a = σ = 1, cut at R = 2) on [−10, 10]² at spacing 0.05 (400² cells), 500 targets
in the left 40 % of Q, half the agents near a target and half in the right half of Q. One *step* is
``Simulator.step`` (fields, what each agent knows, laws, motion, the communication round).
Every case starts from the same state; the first steps compile and fill the tables, then the
median of ``--reps`` steps is reported, and its ratio to the global step measured in the same
run. With ``--accuracy A`` each decentralised case is also stepped with ``[communication]
accuracy = A`` (the potential field's corrections on a coarser grid away from each agent), and
the per-agent error of that potential field against the exact method is measured at the exact
run's last state (max over the agents on the potential field of |u − u_exact|, over the largest
|u_exact|; and the largest change of the ``estimate_error`` probe).
Usage: ``python benchmarks/bench_communication.py [--n 1000] [--reps 5] [--accuracy 0.02]
[--json out]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time

import numpy as np

import dfswarm as dfs
from dfswarm.apps.bench import paper_case
from dfswarm.apps.bench_table import processor_name
from dfswarm.sim.information import Communication, knowledge_model


def scenario(n: int, comm: Communication | None) -> dfs.Scenario:
    case = paper_case("comm", "switching", n, 2)
    task = case.task
    group = dfs.AgentGroup(case.positions, case.footprint)
    law = dfs.make_law("switching", neighborhood=case.neighborhood)
    return dfs.Scenario(case.grid, [group], [task], law=law, communication=comm)


def time_steps(sc: dfs.Scenario, reps: int, warm: int = 2) -> dict:
    sim = dfs.Simulator(sc)
    s = sim.reset()
    for _ in range(warm):
        s, _ = sim.step(s)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        s, _ = sim.step(s)
        times.append(time.perf_counter() - t0)
    ev = sim.evaluate(s)
    pf = int((ev.mode == 1).sum())  # Mode.POTENTIAL
    view = ev.informed
    splats = 0
    if view is not None:  # the per-agent corrections the potential field needed
        splats = int(view.splats(0, np.flatnonzero(ev.mode == 1), None)[1][-1])
    return {"median_s": statistics.median(times), "min_s": min(times), "pf_agents": pf,
            "pf_splats": splats, "_at": (sim, s, ev)}  # fmt: skip


def accuracy_error(at, comm: Communication) -> tuple[float, float]:
    """(potential-field error, estimate_error change) of ``comm`` against the exact method,
    at the exact run's last state, for its agents on the potential field."""
    sim, s, ev = at
    agents = np.flatnonzero(ev.mode == 1)
    exact = ev.informed
    approx = knowledge_model(comm).fields(exact.fs, s)
    law = sim.laws[0].potential if hasattr(sim.laws[0], "potential") else sim.laws[0]
    gpf, gd = law.gamma_pf, law.gamma_d
    want, got = exact.potential(agents, gpf, gd), approx.potential(agents, gpf, gd)
    err = float(np.linalg.norm(got - want, axis=1).max() / np.linalg.norm(want, axis=1).max())
    est = float(np.nanmax(np.abs(approx.estimate_error() - exact.estimate_error())))
    return err, est


def machine() -> str:
    """The CPU model and how many logical CPUs this process may use (Linux: /proc/cpuinfo)."""
    model = processor_name()
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{model}, {cpus} logical CPUs"


CASES = [
    ("global", None),
    ("neighbors r=1", Communication("neighbors", range=1.0)),
    ("neighbors r=2", Communication("neighbors", range=2.0)),
    ("neighbors r=4", Communication("neighbors", range=4.0)),
    ("neighbors r=inf", Communication("neighbors")),
    ("gossip r=2", Communication("gossip", range=2.0)),
    ("gossip r=4", Communication("gossip", range=4.0)),
    ("gossip r=inf", Communication("gossip")),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", default=None, help="comma-separated case names")
    ap.add_argument("--accuracy", type=float, default=None,
                    help="also step each decentralised case with this accuracy")  # fmt: skip
    a = ap.parse_args()
    rows = []
    ref = None
    for name, comm in CASES:
        if a.only and name != "global" and name not in a.only.split(","):
            continue
        r = time_steps(scenario(a.n, comm), a.reps)
        at = r.pop("_at")
        ref = r["median_s"] if ref is None else ref
        r.update(name=name, ratio=r["median_s"] / ref)
        rows.append(r)
        print(f"{name:22s} {r['median_s'] * 1e3:9.1f} ms  {r['ratio']:6.2f}x  (min "
              f"{r['min_s'] * 1e3:.1f} ms, {r['pf_agents']} agents on the potential field, "
              f"{r['pf_splats']} DF corrections)",
              flush=True)  # fmt: skip
        if a.accuracy is None or comm is None or comm.is_global:
            continue
        fast = dataclasses.replace(comm, accuracy=a.accuracy)
        q = time_steps(scenario(a.n, fast), a.reps)
        q.pop("_at")
        err, est = accuracy_error(at, fast)
        q.update(name=f"{name} accuracy={a.accuracy:g}", ratio=q["median_s"] / ref,
                 speedup=r["median_s"] / q["median_s"], pf_error=err,
                 estimate_error_change=est)  # fmt: skip
        rows.append(q)
        print(f"{q['name']:22s} {q['median_s'] * 1e3:9.1f} ms  {q['ratio']:6.2f}x  "
              f"({q['speedup']:.1f}x faster than exact; potential-field error {err:.1e} of "
              f"the largest, estimate_error changed by {est:.1e})", flush=True)  # fmt: skip
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"n": a.n, "reps": a.reps, "accuracy": a.accuracy, "machine": machine(),
                       "rows": rows}, f, indent=1)  # fmt: skip


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
