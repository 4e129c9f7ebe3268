"""``dfswarm bench``: dfswarm's control step against a dense reference step, in one run.

A *step* is one full control step of the time loop: splat every agent's DF, form E = D* − D
and J, run the law for every agent, integrate (Eq. 1, clipped to Q). dfswarm's step is
:meth:`Simulator.step` itself (bound once, positions evolving from step to step), the code
:func:`dfswarm.simulate` runs; the profiles time its pieces (Engine.evaluate, the local
integrals, the potential field, run_laws). The
dense reference step (:func:`dense_step`) does the same arithmetic the plain way: every agent
over every cell of the grid, in NumPy (the engine's reference backend), under the law's own
``step``. Both start from the same seeded configuration in every
repetition, and their commands are compared (the check column).

Each case is also a whole mission (:mod:`.bench_cases`: a scenario a user could write) run
through :func:`dfswarm.simulate` on one core — the Simulator built, D* drawn, every step
recorded as the mission says, the Result made — timed as wall time per step beside the same
steps by ``Simulator.step`` (:func:`time_simulate`): what users meet, and its ratio.

Timing: ``time.perf_counter``, compiled kernels warmed up first, the median of several
repetitions (the spread is reported); every case on one thread (``threads=1``: one core) and
on all (``threads``, default every core), side by side. Memory:
``tracemalloc`` peak of one step (NumPy arrays; Numba's and pocketfft's scratch are not
traced) and the process's peak RSS (``ru_maxrss``, which only grows) after each case.
Agent·cell updates per second = N·k² / step time, k = 2·support / h.
"""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from ..core.binding import Slot
from ..core.engine import Engine
from ..core.grid import Grid
from ..core.jit import resolve_threads
from ..sim.control import run_laws
from ..sim.laws import GRADIENT, POTENTIAL
from ..sim.simulate import simulate
from ..sim.simulator import Simulator
from .bench_cases import (
    LAW_NAMES,
    Case,
    case_list,
    coverage_case,
    footprint_case,
    full_demand_case,
    gaussian_features,
    make_case,
    paper_case,
    scaling_list,
)
from .bench_table import processor_name

__all__ = ["LAW_NAMES", "Case", "coverage_case", "footprint_case", "full_demand_case",
           "gaussian_features", "main", "make_case", "paper_case", "run", "run_case"]  # fmt: skip


# ------------------------------------------------------------------ dfswarm's step
class FastStep:
    """dfswarm's step on a case: the real :class:`Simulator` (``evaluate`` + ``step``), bound
    once, positions evolving from step to step."""

    def __init__(self, case: Case, threads: int | None = None) -> None:
        self.case = case
        self.sim = Simulator(case.scenario(), threads=threads)
        self.state0 = self.sim.reset()
        self.state = self.state0
        self.engine = self.sim.engine

    def evaluate0(self):
        """The evaluation of the initial configuration (a fresh state: not from the cache)."""
        return self.sim.evaluate(self.state0.replace())

    def __call__(self) -> None:
        """One simulated step from the current state (restarting after 200 steps, so that the
        configuration stays that of the case)."""
        if self.state.step >= 200:
            self.state = self.state0
        self.state, _ = self.sim.step(self.state)

    def pf_methods(self) -> str:
        return ",".join(sorted(self.sim.pf_counts)) or "-"


# ------------------------------------------------------------------ the dense reference step
def dense_engine(case: Case, n: int | None = None) -> Engine:
    """The engine's reference backend (every agent over every cell, plain NumPy) bound to the
    case's first ``n`` agents (all by default)."""
    eng = Engine(case.grid, [case.task], backend="reference")
    eng.bind([Slot(a, 0, case.footprint) for a in range(case.n if n is None else n)])
    return eng


def dense_step(case: Case, eng: Engine, pos: np.ndarray, th: np.ndarray):
    """One control step the plain way: the fields, J and the laws' integrals from the
    reference backend (D = Σ_i D_i and −∂J/∂p, C_i^R, ∫D_i, Eq. 15 summed over every cell for
    every agent that needs them), then the law's own ``step`` — the law is not copied here,
    only the arithmetic under it is done densely."""
    fs = eng.evaluate(pos, th, 0.0)
    law = case.law()
    u, _, st = law.step(law.init(len(pos)), fs, np.arange(len(pos)))
    return u, st.mode, fs.cost


# ------------------------------------------------------------------ timing helpers
def _times(fn, reps: int, min_total: float = 0.0, max_total: float = math.inf) -> list[float]:
    """Run ``fn`` ``reps`` times (more while under ``min_total`` s, fewer past ``max_total``)."""
    out: list[float] = []
    while True:
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
        total = sum(out)
        if len(out) >= reps and total >= min_total:
            return out
        if total >= max_total:
            return out


def _peak_traced(fn) -> float:
    """tracemalloc peak (MB) of one call of ``fn``."""
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def _rss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 2**20 if sys.platform == "darwin" else r / 1024.0


# ------------------------------------------------------------------ one case
def _time_steps(fast: FastStep, budget: float) -> list[float]:
    fast()  # compiles (first case), fills the static D* cache
    return _times(fast, reps=7, min_total=0.3, max_total=budget)


def time_simulate(case: Case, step_s: float, budget: float, reps: int = 5,
                  max_reps: int = 9, spend: float | None = None,
                  steps: int | None = None) -> dict[str, Any]:  # fmt: skip
    """The case's mission through ``simulate()`` (one core, recording every ``record_every``-th
    step as the mission says: the Simulator built, D* drawn, reset, stepped, recorded, the
    Result assembled) against the same steps through ``Simulator.step`` on a simulator built
    beforehand, in alternating pairs: ``reps`` pairs, and more (up to ``max_reps``) while the
    pairs so far took under ``spend`` s (None: 4 × ``budget``), since a short run's ratio moves
    by ±25 % with the load of a shared machine. The run is the mission's own duration, cut to
    about ``budget`` s at ``step_s`` a step (at least 10 steps), unless ``steps`` says how
    many. Per step: the wall time over the steps taken; the ratio: the median of the pairs'
    ratios (each pair ran within a few seconds, under about the same load)."""
    sc = case.scenario()
    if steps is None:
        steps = int(round(sc.duration / sc.dt))
        steps = max(1, min(steps, max(10, int(budget / max(step_s, 1e-9)))))
    duration = steps * sc.dt
    sim = Simulator(sc, duration=duration, threads=1)

    def loop() -> int:
        state, k = sim.reset(), 0
        while not sim.finished(state):
            state, _ = sim.step(state)
            k += 1
        return k

    loop()  # D* drawn, every kernel compiled
    wall: list[float] = []
    step: list[float] = []
    taken = steps
    spend = 4.0 * budget if spend is None else spend
    t_start = time.perf_counter()
    while len(wall) < reps or (len(wall) < max_reps and time.perf_counter() - t_start < spend):
        t0 = time.perf_counter()
        res = simulate(sc, duration=duration, threads=1)
        wall.append((time.perf_counter() - t0) / max(res.steps, 1))
        taken = res.steps
        t0 = time.perf_counter()
        k = loop()
        step.append((time.perf_counter() - t0) / max(k, 1))
    sim_s, loop_s = statistics.median(wall), statistics.median(step)
    pairs = [w / s for w, s in zip(wall, step, strict=True)]
    ratio = statistics.median(pairs)
    return {"sim_s": sim_s, "sim_min_s": min(wall), "sim_max_s": max(wall), "sim_reps": len(wall),
            "sim_steps": taken, "sim_record_every": sc.record_every, "steploop_s": loop_s,
            "sim_ratio": ratio, "sim_pair_ratios": pairs,
            # what a run costs beside its steps (build, D*, first evaluation, recording, Result)
            "sim_overhead_s": (ratio - 1.0) * loop_s * taken}  # fmt: skip


def time_control(case: Case, threads: int) -> dict[str, Any]:
    """``Scenario.control`` (the fields and one law's command at one configuration, computed
    from scratch: no incremental tiles) at the case's start, on one core and on ``threads``."""
    sc = case.scenario()
    out: dict[str, Any] = {}
    for key, n in (("control_s", 1), ("control_all_s", threads)):
        sc.engine.threads = n  # the scenario's own engine, on n threads (results are the same)
        sc.control(case.positions, case.law_name)  # compiled, D* drawn
        t = _times(lambda: sc.control(case.positions, case.law_name), reps=7, min_total=0.3,
                   max_total=5.0)  # fmt: skip
        out[key] = statistics.median(t)
    out["control_updates_per_s"] = case.n * case.k**2 / out["control_s"]
    return out


def run_case(case: Case, dense_budget_s: float, dense_cost: dict[str, float], log,
             threads: int, sim_budget_s: float = 1.5) -> dict:  # fmt: skip
    """Time dfswarm's step on one core and on ``threads`` cores, the mission through
    ``simulate()`` (:func:`time_simulate`, about ``sim_budget_s`` a run) and (budget allowing)
    the dense step on the same configuration."""
    t_setup = time.perf_counter()
    one = FastStep(case, threads=1)
    ev = one.evaluate0()
    setup_s = time.perf_counter() - t_setup
    u_fast, mode_fast, cost_fast = ev.command.copy(), ev.mode.copy(), ev.cost
    demand = float(np.mean(ev.fields.error[0] > 0.0))  # now: the next step reuses the arrays
    budget = 10.0
    ft = _time_steps(one, budget)
    mem_fast = _peak_traced(one)
    fast_s = statistics.median(ft)
    simulated = time_simulate(case, fast_s, sim_budget_s)
    row: dict[str, Any] = {
        "case": case.name,
        "kind": case.kind,
        "law": case.law_name,
        "footprint": type(case.footprint).__name__.removesuffix("Footprint").lower(),
        "n_agents": case.n,
        "grid": list(case.grid.shape),
        "cells": case.grid.size,
        "k": round(case.k, 2),
        "fast_s": fast_s,
        "fast_min_s": min(ft),
        "fast_max_s": max(ft),
        "fast_reps": len(ft),
        "setup_s": setup_s,
        "updates_per_s": case.n * case.k**2 / fast_s,
        "mem_fast_traced_mb": mem_fast,
        "demand_cells": demand,
        "modes": {
            "gradient": int(np.sum(mode_fast == GRADIENT)),
            "potential": int(np.sum(mode_fast == POTENTIAL)),
        },
        "pf_method": one.pf_methods(),
        "cost": cost_fast,
        "threads": threads,
        **simulated,
    }
    if case.kind == "full demand" and case.n <= 1000:  # the Scenario.control figure
        row.update(time_control(case, threads))
    if threads > 1:
        many = FastStep(case, threads=threads)
        ev_m = many.evaluate0()
        mt = _time_steps(many, budget)
        row.update(
            all_s=statistics.median(mt),
            all_min_s=min(mt),
            all_max_s=max(mt),
            speedup=fast_s / statistics.median(mt),
            # the thread count changes no bit of the result
            threads_identical=bool(
                np.array_equal(ev_m.command, u_fast) and np.array_equal(ev_m.mode, mode_fast)
                and ev_m.cost == cost_fast
            ),
        )  # fmt: skip
        del many
    # the dense reference, unless its estimated time is past the budget
    G = case.grid.size
    per = dense_cost.get(case.law_name, max(dense_cost.values(), default=0.0))
    estimate = per * case.n * G
    if not case.dense or estimate > dense_budget_s:
        reason = f"estimated {estimate:.0f} s > budget {dense_budget_s:.0f} s"
        if not case.dense:
            reason = f"dfswarm only (dense estimated {estimate:.0f} s per step)"
        row.update(dense_s=None, dense_skipped=reason, ratio=None)
        log(f"  {case.name}: dense reference skipped — {reason}")
    else:
        eng = dense_engine(case)
        eng.desired(0, 0.0)  # the static D* is cached, as the fast step's is
        pos0 = one.state0.positions.copy()
        th0 = np.zeros(case.n)
        last: list = []

        def dense():
            last[:] = [dense_step(case, eng, pos0, th0)]

        dt_ = _times(dense, reps=3, min_total=0.0, max_total=max(dense_budget_s / 5, 1.0))
        u_ref, mode_ref, cost_ref = last[0]
        dense_s = statistics.median(dt_)
        few = min(case.n, 2)  # the dense step's memory is O(G) whatever N: measured on 2 agents
        eng_few = dense_engine(case, few)
        eng_few.desired(0, 0.0)
        mem_dense = _peak_traced(lambda: dense_step(case, eng_few, pos0[:few], th0[:few]))
        dense_cost[case.law_name] = max(dense_cost.get(case.law_name, 0.0), dense_s / case.n / G)
        scale = max(float(np.max(np.abs(u_ref))), 1e-300)
        row.update(
            dense_s=dense_s,
            dense_reps=len(dt_),
            dense_skipped=None,
            ratio=dense_s / fast_s,
            mem_dense_traced_mb=mem_dense,
            check_u_rel=float(np.max(np.abs(u_fast - u_ref)) / scale),
            check_modes_agree=float(np.mean(mode_fast == mode_ref)),
            check_cost_rel=abs(cost_fast - cost_ref) / max(abs(cost_ref), 1e-300),
        )
    row["rss_peak_mb"] = _rss_mb()
    return row


def pf_accuracy(case: Case, n_check: int = 64) -> dict[str, float]:
    """The potential field of dfswarm's evaluation against the direct sum over every cell,
    per agent (|u − u_direct| / |u_direct|), for up to ``n_check`` agents of the case."""
    fast = FastStep(case, threads=1)
    fs = fast.evaluate0().fields
    agents = np.arange(min(case.n, n_check))
    pot = case.law() if case.law_name == "potential" else case.law().potential
    eng = fast.engine
    got = fs.potential(agents, pot.gamma_pf, pot.gamma_d)
    method = eng.last_pf_method
    old = eng.pf_method
    eng.pf_method = "direct"
    try:
        ref = fs.potential(agents, pot.gamma_pf, pot.gamma_d)
    finally:
        eng.pf_method = old
        eng.last_pf_method = ""
    err = np.linalg.norm(got - ref, axis=1) / np.maximum(np.linalg.norm(ref, axis=1), 1e-300)
    return {"method": method, "max_rel_err": float(err.max()), "agents": len(agents)}


# ------------------------------------------------------------------ profiles and limits
def profile_step(case: Case, threads: int = 1) -> dict[str, Any]:
    """Where a simulated step's time goes (medians, s), with the simulator's own pieces:
    Engine.evaluate (splat + E, J, W, ρ), the local integrals, the potential field, run_laws
    (every law on the fields), and the whole Simulator.step. Every timed call alternates
    between two consecutive states of the run, so that an incremental evaluation does a real
    step's work (evaluating one state twice would cost nothing); ``dirty share`` is the share
    of the grid's tiles such a step recomputes (1: a full evaluation)."""
    fast = FastStep(case, threads=threads)
    sim, eng = fast.sim, fast.engine
    fast()
    states = (fast.state, sim.step(fast.state)[0])
    flip = [0]

    def pick():
        flip[0] ^= 1
        return states[flip[0]]

    def fields():
        st = pick()
        return eng.evaluate(st.positions, st.headings, 0.0)

    state = states[0]
    agents = np.arange(case.n)
    law = case.law()
    fs = fields()
    loc = fs.local(agents, case.neighborhood)
    pf = agents[np.asarray(law.modes(loc)) == POTENTIAL] if case.law_name == "switching" else agents
    pot = law if case.law_name == "potential" else getattr(law, "potential", law)
    members = sim.members(state)

    def potential():
        fs = fields()  # the spreading onto coarse nodes is kept between consecutive steps
        return fs.potential(pf, pot.gamma_pf, pot.gamma_d) if hasattr(pot, "gamma_pf") else None

    parts = {
        "evaluate (splat + E, J, W, ρ)": fields,
        "local integrals (−∂J/∂p, C_i^R, ∫D_i)": lambda: fs.local(agents, case.neighborhood),
        f"evaluate + potential field ({len(pf)} agents)": potential,
        "run_laws (every law on the fields)": lambda: run_laws(
            sim.laws, sim.law_states_for(state), fs, members
        ),
        "whole Simulator.step": lambda: sim.step(pick().replace()),
    }  # fmt: skip
    out: dict[str, Any] = {"threads": threads}
    for name, fn in parts.items():
        eng.last_pf_method = ""
        fn()
        if name.startswith("local") or name.startswith("run_laws"):
            fs = fields()  # these read the fields of one state (buffers are reused)
        out[name] = statistics.median(_times(fn, reps=5, min_total=0.2, max_total=5.0))
        if "potential" in name:
            out["potential field method"] = eng.last_pf_method or "-"
        if name.startswith("evaluate ("):
            out["dirty share"] = eng.last_dirty
    eng.last_pf_method = ""
    return out


def machine_limits(cells: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """Floors measured in this run: one pass over the grid, and the FFTs of the padded size."""
    import scipy.fft as sfft

    from ..core.potential_fft import PotentialFFT, padded_shape

    def med(fn):
        fn()
        return statistics.median(_times(fn, reps=5, min_total=0.1, max_total=3.0))

    out: dict[str, dict[str, float]] = {}
    for n in cells:
        g = Grid(((0.0, float(n)), (0.0, float(n))), 1.0)
        a = np.random.default_rng(0).random(g.shape)
        b = np.empty_like(a)
        L = padded_shape(g, coarsen=1)
        x = a.astype(np.float32)
        one = PotentialFFT(g, 1.0, 1e-6, coarsen=1)
        two = PotentialFFT(g, 1.0, 1e-6)  # the default two-level far field
        rho = np.maximum(a - 0.5, 0.0)
        out[f"{n}²"] = {
            "one pass b = a − 1 (s)": med(lambda a=a, b=b: np.subtract(a, 1.0, out=b)),
            f"rfft2 {L[0]}² float32 (s)": med(lambda x=x, L=L: sfft.rfft2(x, s=L, workers=1)),
            "far field, single level: 1 forward + 2 inverse FFTs (s)": med(
                lambda P=one, rho=rho: P.node_fields(rho)
            ),
            f"far field, two-level (coarsen {two.coarsen}): spread + FFTs (s)": med(
                lambda P=two, rho=rho: P.node_fields(rho)
            ),
        }
    return out


def fig4a_wall(quick: bool, threads: int = 1) -> dict[str, Any]:
    """Wall time of the bundled Figure 4a simulation, JIT warmed up first."""
    from ..mission.load import load_scenario

    sc = load_scenario("fig4a")
    source = "bundled fig4a scenario"
    simulate(sc, duration=10 * sc.dt, threads=threads)  # warm up
    reps = 3 if quick else 7
    runs = []
    for _ in range(reps):
        t0 = time.perf_counter()
        res = simulate(sc, threads=threads)
        runs.append(time.perf_counter() - t0)
    assert res is not None  # reps >= 3
    return {
        "source": source,
        "threads": threads,
        "steps": res.steps,
        "grid": list(sc.grid.shape),
        "n_agents": sc.n_agents,
        "wall_s": statistics.median(runs),
        "wall_min_s": min(runs),
        "wall_max_s": max(runs),
        "reps": reps,
        "final_cost": float(res.cost[-1]),
        "pf_methods": dict(res.pf_methods),
    }


def first_run() -> dict[str, Any]:
    """``dfswarm run fig4a`` in a fresh process with an empty compilation cache (what a user
    sees right after installing), then once more with the cache filled; wall seconds each."""
    import subprocess
    import tempfile

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"))
        cmd = [sys.executable, "-m", "dfswarm", "run", "fig4a", "--quiet"]
        for label in ("first run (empty cache)", "second run (cache filled)"):
            t0 = time.perf_counter()
            proc = subprocess.run([*cmd, "--out", str(Path(tmp) / label[:5])], env=env,
                                  capture_output=True, text=True, check=False)  # fmt: skip
            out[label] = time.perf_counter() - t0
            if proc.returncode != 0:
                out["error"] = proc.stderr.strip().splitlines()[-1:]
                break
    return out


def machine_info() -> dict[str, Any]:
    import numba
    import scipy

    cpu = processor_name()
    env = ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_CORETYPE")
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "env": {k: os.environ.get(k) for k in env},
        "load_average_at_start": list(load) if load else None,
    }


# ------------------------------------------------------------------ targets and report
def check_targets(rows: list[dict], fig: dict, fig_all: dict, first: dict) -> list[dict]:
    by = {r["case"]: r for r in rows}
    out = []

    def target(name, case, key, unit, ok):
        r = by.get(case)
        if r and r.get(key) is not None:
            out.append(_target(name, r[key], unit, ok(r[key])))

    for lw in LAW_NAMES:
        target(f"≥100× dense, 1000 agents, {lw}", f"1000 agents {lw}", "ratio", "×",
               lambda v: v >= 100)  # fmt: skip
    target("full demand, 1000 agents 400², switching ≤ 10 ms", "full 1000 switching", "fast_s",
           "s", lambda v: v <= 0.010)  # fmt: skip
    target("full demand 10,000 agents 1024², switching < 0.25 s", "full 1024² 10000", "fast_s",
           "s", lambda v: v < 0.25)  # fmt: skip
    target("full demand 10,000 agents 1024²: memory < 2 GB (peak RSS)", "full 1024² 10000",
           "rss_peak_mb", "MB", lambda v: v < 2048)  # fmt: skip
    target("full demand 100,000 agents 4096², switching < 2 s", "full 4096² 100000", "fast_s",
           "s", lambda v: v < 2.0)  # fmt: skip
    target("full demand 100,000 agents 4096²: memory < 8 GB (peak RSS)", "full 4096² 100000",
           "rss_peak_mb", "MB", lambda v: v < 8192)  # fmt: skip
    target("full demand, 1000 agents 400²: Scenario.control(switching) ≥ 5e8 agent·cell/s",
           "full 1000 switching", "control_updates_per_s", "/s", lambda v: v >= 5e8)  # fmt: skip
    target("full demand, 1000 agents 400²: a switching step ≥ 5e8 agent·cell/s",
           "full 1000 switching", "updates_per_s", "/s", lambda v: v >= 5e8)  # fmt: skip
    target("gradient, 1000 agents 400² ≥ 1.5e9 agent·cell/s", "1000 agents gradient",
           "updates_per_s", "/s", lambda v: v >= 1.5e9)  # fmt: skip
    for shape in ("disk", "raster"):
        target(f"{shape} footprints ≥ 3e8 agent·cell/s", f"1000 {shape}", "updates_per_s", "/s",
               lambda v: v >= 3e8)  # fmt: skip
    for case in ("1000 agents switching", "full 1000 switching", "1024² 10000",
                 "full 1024² 10000", "full 4096² 100000"):  # fmt: skip
        target(f"all cores ≥ 1.7× one core: {case}", case, "speedup", "×", lambda v: v >= 1.7)
    for n, lim in ((32, 0.0018), (128, 0.0045), (512, 0.012)):
        target(f"CoverageControl-like {n} robots, switching, simulate() ≤ {lim * 1e3:g} ms a step",
               f"CC {n} switching", "sim_s", "s", lambda v, lim=lim: v <= lim)  # fmt: skip
    for r in rows:
        if r["kind"] == "coverage" and r.get("sim_ratio") is not None:
            target(f"simulate() ≤ 1.1× Simulator.step a step: {r['case']}", r["case"],
                   "sim_ratio", "×", lambda v: v <= 1.1)  # fmt: skip
    out.append(_target("Figure 4a simulation < 0.5 s (one core)", fig["wall_s"], "s",
                       fig["wall_s"] < 0.5))  # fmt: skip
    if fig_all:
        out.append(_target("Figure 4a simulation < 0.5 s (all cores)", fig_all["wall_s"], "s",
                           fig_all["wall_s"] < 0.5))  # fmt: skip
    t = first.get("first run (empty cache)")
    if t is not None:
        out.append(_target("first `dfswarm run fig4a` after install < 10 s", t, "s", t < 10.0))
    return out


def _target(name: str, value: float, unit: str, ok: bool) -> dict[str, Any]:
    return {"target": name, "value": value, "unit": unit, "holds": bool(ok)}


def _fmt_s(s: float | None) -> str:
    if s is None:
        return "skipped"
    if s < 1e-3:
        return f"{s * 1e6:.0f} µs"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def format_report(res: dict) -> str:
    m = res["machine"]
    th = res["threads"]
    lines = [
        f"dfswarm bench — simulated steps (Simulator.step), one core and all {th} cores, medians "
        "of repeated steps (spread of one core: min–max)",
        f"machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}",
        f"python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, numba {m['numba']}; "
        f"env {m['env']}; load average at start {m['load_average_at_start']}",
        "memory: traced = tracemalloc peak of one dfswarm step (NumPy arrays only; the dense "
        "step's, O(G), is in the JSON); RSS = process peak ru_maxrss so far",
        "simulate(): the mission run by simulate() on one core (built, recorded, Result made), "
        "wall time per step over its steps; ×step: that against the same steps by "
        "Simulator.step (the run: the mission's duration, cut to a time budget; the median of "
        "5-9 alternating pairs' ratios; sim_overhead_s in the JSON is what a run costs beside "
        "its steps)",
        "",
    ]
    hdr = (
        f"{'case':<22}{'law':<10}{'N':>6} {'grid':>10}{'k':>4} {'E>0':>4}  {'1 core':>9} "
        f"{'(spread)':>19} {f'{th} cores':>9} {'×':>5}  {'simulate()':>10} {'×step':>5}  "
        f"{'dense':>8} {'ratio':>6}  "
        f"{'agent·cell/s':>12} {'MB':>6} {'RSS':>6}  {'modes G/P':>11} {'PF':>6}  check"
    )
    lines += [hdr, "-" * len(hdr)]
    for r in res["cases"] + res.get("scaling", []):
        spread = f"{_fmt_s(r['fast_min_s'])}–{_fmt_s(r['fast_max_s'])}"
        ratio = f"{r['ratio']:.0f}×" if r.get("ratio") else "-"
        chk = (
            f"|Δu|/|u| {r['check_u_rel']:.1e}, modes {100 * r['check_modes_agree']:.0f}%"
            if r.get("dense_s")
            else r.get("dense_skipped") or ""
        )
        if r.get("all_s") is not None and not r.get("threads_identical", True):
            chk += " THREADS DIFFER"
        sp = f"{r['speedup']:.2f}" if r.get("speedup") else "-"
        sr = f"{r['sim_ratio']:.2f}" if r.get("sim_ratio") else "-"
        grid = "×".join(str(v) for v in r["grid"])
        lines.append(
            f"{r['case']:<22}{r['law']:<10}{r['n_agents']:>6} {grid:>10}{r['k']:>4.0f} "
            f"{100 * r['demand_cells']:>3.0f}%  {_fmt_s(r['fast_s']):>9} "
            f"{'(' + spread + ')':>19} {_fmt_s(r.get('all_s')):>9} {sp:>5}  "
            f"{_fmt_s(r.get('sim_s')):>10} {sr:>5}  "
            f"{_fmt_s(r.get('dense_s')):>8} {ratio:>6}  {r['updates_per_s']:>12.2e} "
            f"{r['mem_fast_traced_mb']:>6.0f} {r['rss_peak_mb']:>6.0f}  "
            f"{r['modes']['gradient']:>5}/{r['modes']['potential']:<5} {r['pf_method']:>6}  {chk}"
        )
    lines.append("")
    for f in (res["fig4a"], res.get("fig4a_all")):
        if not f:
            continue
        lines.append(
            f"Figure 4a simulation ({f['source']}, {f['threads']} thread(s)): {f['steps']} "
            f"steps, {f['n_agents']} agents, {'×'.join(map(str, f['grid']))} cells: "
            f"{f['wall_s']:.3f} s wall (median of {f['reps']}, {f['wall_min_s']:.3f}–"
            f"{f['wall_max_s']:.3f} s; JIT warmed up); potential field by {f['pf_methods']}"
        )
    if res.get("first_run"):
        lines.append("First `dfswarm run fig4a` (fresh process, empty compilation cache, then "
                     "filled): " + "; ".join(f"{k} {v:.1f} s" for k, v in res["first_run"].items()
                                             if isinstance(v, float)))  # fmt: skip
    if res.get("pf_accuracy"):
        lines += ["", "Potential field against the direct sum over every cell (per agent):"]
        for name, a in res["pf_accuracy"].items():
            lines.append(f"  {name}: {a['method']}, worst |Δu|/|u| {a['max_rel_err']:.1e} over "
                         f"{a['agents']} agents")  # fmt: skip
    lines += ["", "Where the time goes (median s per call):"]
    for name, prof in res["profiles"].items():
        lines.append(f"  {name}:")
        for part, v in prof.items():
            text = f"{v:.2f}" if part == "dirty share" else _fmt_s(v) if isinstance(v, float) else v
            lines.append(f"    {part:<42} {text}")
    lines += ["", "Machine floors measured in this run (median s, one core):"]
    for size, d in res["limits"].items():
        lines.append(f"  {size}: " + "; ".join(f"{k} {_fmt_s(v)}" for k, v in d.items()))
    lines += ["", "Speed goals of dfswarm (measured on this machine, in this run):"]
    for t in res["targets"]:
        v = t["value"]
        val = f"{v:.3g} {t['unit']}"
        lines.append(f"  [{'met' if t['holds'] else 'not met'}] {t['target']}: {val}")
    lines.append(f"\ntotal bench time {res['total_s']:.0f} s")
    return "\n".join(lines)


# ------------------------------------------------------------------ plot
def _grids(rows: list[dict]) -> str:
    """The grids of a series whose points differ in grid too ("400² / 1024²")."""
    sides = sorted({round(math.sqrt(r["cells"])) for r in rows})
    return " / ".join(f"{s}²" for s in sides)


def plot_scaling(res: dict, path: str | Path) -> Path:
    """Step time against N (at 400² and 1024² cells) and against G (at 128 agents), log-log,
    one core and all cores."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    from ..output.plot import save_figure

    rows = res["cases"] + res.get("scaling", [])
    sw = [r for r in rows if r["law"] == "switching"]

    def series(prefixes: tuple[str, ...], key: str) -> list[dict]:
        return sorted((r for r in sw if r["case"].startswith(prefixes)), key=lambda r: r[key])

    by_n = series(("paper ", "1000 agents ", "N sweep "), "n_agents")
    by_n_big = series(("1024² ",), "n_agents")
    by_n_full = series(("full ",), "n_agents")
    by_n_cc = series(("CC ",), "n_agents")
    by_g = series(("G sweep ",), "cells")
    fig = Figure(figsize=(13, 6.2))
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": (1.4, 1.0)})
    th = res["threads"]
    for ax, groups, key, xlabel in (
        (axes[0], ((by_n, "400², k = 80"), (by_n_big, "1024², k = 64"),
                   (by_n_full, "full demand, " + _grids(by_n_full)),
                   (by_n_cc, "CoverageControl-like 1024²")),
         "n_agents", "agents N"),
        (axes[1], ((by_g, "128 agents, k = 64"),), "cells", "grid cells G"),
    ):  # fmt: skip
        for i, (pts, label) in enumerate(groups):
            if not pts:
                continue
            color = f"C{i}"
            x = [r[key] for r in pts]
            ax.loglog(x, [r["fast_s"] for r in pts], "o-", color=color, label=f"1 core, {label}")
            many = [(r[key], r["all_s"]) for r in pts if r.get("all_s")]
            if many:
                ax.loglog(*zip(*many, strict=True), "^:", color=color,
                          label=f"{th} cores, {label}")  # fmt: skip
            dense = [(r[key], r["dense_s"]) for r in pts if r.get("dense_s")]
            if dense:
                ax.loglog(*zip(*dense, strict=True), "s--", color=color, alpha=0.5,
                          label=f"dense reference, {label}")  # fmt: skip
        ax.set_xlabel(xlabel)
        ax.set_ylabel("switching step time (s)")
        ax.grid(True, which="both", alpha=0.3)
        if ax is axes[0]:  # many series: under the panel, not over its points
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
        else:
            ax.legend(fontsize=7)
            cells = sorted({r["cells"] for r in by_g})
            ax.xaxis.set_minor_formatter(NullFormatter())  # the measured sizes instead
            ax.set_xticks(cells, [f"{round(math.sqrt(c))}²" for c in cells])
    fig.suptitle(f"dfswarm bench, {res['machine']['cpu']}: one core and {th} cores", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path, dpi=120)


# ------------------------------------------------------------------ entry point
def run(quick: bool = False, log=print, threads: int | None = None) -> dict:
    """Run the benchmark and return its results (no printing of the table). Each case is timed
    on one core and on ``threads`` (default: every core)."""
    t0 = time.perf_counter()
    th = resolve_threads(threads)
    res: dict[str, Any] = {"quick": quick, "machine": machine_info(), "threads": th}
    budget = 8.0 if quick else 40.0
    sim_budget = 0.5 if quick else 1.5
    dense_cost: dict[str, float] = {}
    rows = []
    for case in case_list(quick):
        log(f"… {case.name} ({case.law_name}, N = {case.n}, {case.grid.nx}×{case.grid.ny})")
        rows.append(run_case(case, budget, dense_cost, log, th, sim_budget))
    res["cases"] = rows
    res["scaling"] = []
    for case in scaling_list(quick):
        log(f"… {case.name}")
        res["scaling"].append(run_case(case, budget, dense_cost, log, th, sim_budget))
    log("… Figure 4a simulation")
    res["fig4a"] = fig4a_wall(quick, threads=1)
    res["fig4a_all"] = fig4a_wall(quick, threads=th) if th > 1 else None
    log("… potential-field accuracy")
    acc = [full_demand_case("full 1000", "switching", 1000, 400, 20.0, 40.0, 8, origin=-10.0)]
    acc += [coverage_case(f"CC {n}", "switching", n) for n in ((32,) if quick else (32, 512))]
    res["pf_accuracy"] = {c.name: pf_accuracy(c) for c in acc}
    log("… profiles")
    prof = [
        full_demand_case("full demand 1000 agents", "switching", 1000, 400, 20.0, 40.0, 8,
                         origin=-10.0),
        make_case("10000 agents 1024²", "switching", 10000, 1024, 1024.0, 32, 4),
        coverage_case("CoverageControl-like 32 agents", "switching", 32),
    ]  # fmt: skip
    if not quick:
        prof += [coverage_case(f"CoverageControl-like {n} agents", "switching", n)
                 for n in (128, 512)]  # fmt: skip
    res["profiles"] = {}
    for c in prof:
        for t in sorted({1, th}):
            key = f"{c.name} {c.law_name} step ({c.grid.nx}² cells, {t} thread(s))"
            res["profiles"][key] = profile_step(c, threads=t)
    res["limits"] = machine_limits((400, 1024))
    log("… first run")
    res["first_run"] = first_run()
    res["targets"] = check_targets(rows, res["fig4a"], res["fig4a_all"], res["first_run"])
    res["total_s"] = time.perf_counter() - t0
    return res


def main(json_out: bool = False, plot: str | Path | None = None, quick: bool = False,
         threads: int | None = None) -> dict:  # fmt: skip
    """``dfswarm bench``: run, print the table (or JSON with ``json_out``), optionally plot."""
    log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if json_out else print
    res = run(quick=quick, log=log, threads=threads)
    if plot:
        res["plot"] = str(plot_scaling(res, plot))
    if json_out:
        print(json.dumps(res, indent=2, default=float))
    else:
        print()
        print(format_report(res))
        if plot:
            print(f"scaling plot: {res['plot']}")
    return res
