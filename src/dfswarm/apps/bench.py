"""``dfswarm bench``: dfswarm's control step against a dense reference step, in one run.

A *step* is one full control step of the time loop: splat every agent's DF, form E = D* − D
and J, run the law for every agent, integrate (Eq. 1, clipped to Q). dfswarm's step is
:meth:`Simulator.step` itself (bound once, positions evolving from step to step), the code
:func:`dfswarm.simulate` runs; the profiles time its pieces (Engine.evaluate, the local
integrals, the potential field, run_laws). The
dense reference step (:func:`dense_step`) does the same arithmetic the plain way: every agent
over every cell of the grid, in NumPy. Both start from the same seeded configuration in every
repetition, and their commands are compared (the check column).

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.footprints import DiskFootprint, Footprint, GaussianFootprint, RasterFootprint
from ..core.grid import Grid
from ..core.jit import resolve_threads
from ..core.pfkernel import pf_weight_masked
from ..core.tasks import RasterRegion, Target, Task
from ..sim.control import run_laws
from ..sim.laws import DF_LAWS, GRADIENT, POTENTIAL, make_law
from ..sim.scenario import AgentGroup, Scenario
from ..sim.simulator import Simulator

LAW_NAMES = DF_LAWS  # the laws with a dense reference (the paper's)
DT = 0.05


# ------------------------------------------------------------------ configurations
@dataclass
class Case:
    """One benchmark configuration: grid, DF, agents, demand and law (seeded)."""

    name: str
    law_name: str
    grid: Grid
    footprint: Footprint
    positions: np.ndarray
    task: Task
    neighborhood: float
    dense: bool = True
    kind: str = "mixed"  # mixed | full demand | coverage | footprint

    @property
    def n(self) -> int:
        return len(self.positions)

    @property
    def k(self) -> float:
        """Window width in cells, 2·support/h."""
        return 2.0 * self.footprint.support / min(self.grid.dx, self.grid.dy)

    def law(self):
        return make_law(self.law_name, neighborhood=self.neighborhood)

    def scenario(self) -> Scenario:
        group = AgentGroup(self.positions, self.footprint, law=self.law())
        return Scenario(self.grid, [group], [self.task], law=self.law(), dt=DT,
                        duration=1000 * DT, name=self.name)  # fmt: skip


def _gaussian_case(name, law, grid, R, pos, task, dense=True, kind="mixed") -> Case:
    return Case(name, law, grid, GaussianFootprint(1.0, R / 2.0, R), grid.clip(pos), task, R,
                dense, kind)  # fmt: skip


def make_case(
    name: str, law: str, n: int, cells: int, extent: float, radius_cells: float, seed: int,
    dense: bool = True, origin: float = 0.0,
) -> Case:  # fmt: skip
    """``n`` agents on a ``cells``² grid over [o, o + extent]², Gaussian DFs (σ = R/2, cut at R =
    ``radius_cells`` cells). Targets fill the left 40 % of Q; half the agents start on a target
    (those mostly use the gradient law), the other half in the right half of Q, away from any
    error (those use the potential field): both modes of the switching law are exercised."""
    rng = np.random.default_rng(seed)
    h = extent / cells
    R = radius_cells * h
    grid = Grid(((origin, origin + extent), (origin, origin + extent)), h)
    fp = GaussianFootprint(1.0, R / 2.0, R)
    n_on = max(1, n // 2)
    targets = origin + np.column_stack(
        [rng.uniform(0.05, 0.4, n_on) * extent, rng.uniform(0.05, 0.95, n_on) * extent]
    )
    on = targets + rng.normal(0.0, 0.25 * R, targets.shape)
    off = origin + np.column_stack(
        [rng.uniform(0.5, 1.0, n - n_on) * extent, rng.uniform(0.0, 1.0, n - n_on) * extent]
    )
    task = Task("targets", [Target(fp, tuple(p)) for p in targets])
    return _gaussian_case(name, law, grid, R, np.concatenate([on, off]), task, dense)


def full_demand_case(
    name: str, law: str, n: int, cells: int, extent: float, radius_cells: float, seed: int,
    dense: bool = True, origin: float = 0.0,
) -> Case:  # fmt: skip
    """Demand over the left 65 % of Q at a level 3× what all the agents together could supply
    there (a large area to survey); the agents arrive from the right, more than R from any
    error, so every agent starts in potential-field mode and E > 0 over 65 % of the cells."""
    rng = np.random.default_rng(seed)
    h = extent / cells
    R = radius_cells * h
    grid = Grid(((origin, origin + extent), (origin, origin + extent)), h)
    fp = GaussianFootprint(1.0, R / 2.0, R)
    area = 0.65 * extent * extent
    level = 3.0 * n * fp.integral() / area
    x1 = origin + 0.65 * extent
    region = RasterRegion(np.ones((4, 4)), level, ((origin, x1), (origin, origin + extent)))
    task = Task("survey", [], [region])
    lo = max(0.7, 0.65 + 1.05 * R / extent)  # the neighbourhood R sees no demand at first
    pos = origin + np.column_stack(
        [rng.uniform(lo, 1.0, n) * extent, rng.uniform(0.0, 1.0, n) * extent]
    )
    return _gaussian_case(name, law, grid, R, pos, task, dense, "full demand")


def gaussian_features(cells: int, n_features: int, seed: int) -> np.ndarray:
    """A CoverageControl-like importance map: ``n_features`` Gaussian bumps with centres
    uniform over the map, σ uniform in [cells/25, cells/12] and peaks uniform in [0.5, 1]
    (our own generator, seeded), as an image (row 0 at the top, values in [0, 1])."""
    rng = np.random.default_rng(seed)
    c = np.arange(cells) + 0.5
    img = np.zeros((cells, cells))
    for _ in range(n_features):
        mx, my = rng.uniform(0, cells, 2)
        sig = rng.uniform(cells / 25, cells / 12)
        amp = rng.uniform(0.5, 1.0)
        gy = np.exp(-0.5 * ((c - my) / sig) ** 2)
        gx = np.exp(-0.5 * ((c - mx) / sig) ** 2)
        img += amp * np.outer(gy, gx)
    return img / img.max()


def coverage_case(name: str, law: str, n: int, cells: int = 1024, seed: int = 7,
                  dense: bool = False) -> Case:  # fmt: skip
    """CoverageControl's default kind of world: ``cells``² at spacing 1, the demand a raster
    region of 32 Gaussian features, robots with a Gaussian footprint of radius 32 (σ = 16) and
    neighbourhood 32, placed uniformly at random."""
    grid = Grid(((0.0, float(cells)), (0.0, float(cells))), 1.0)
    img = gaussian_features(cells, 32, seed)
    task = Task("importance", [], [RasterRegion(img, 1.0)])
    pos = np.random.default_rng(seed + 1).uniform(0.0, cells, (n, 2))
    R = 32.0 * cells / 1024
    return _gaussian_case(name, law, grid, R, pos, task, dense, "coverage")


def footprint_case(name: str, shape: str, n: int, seed: int) -> Case:
    """The paper's 400² domain with disk or (unoriented) raster DFs of the Eq. 19 Gaussian's
    reach, gradient law, agents on the targets of :func:`make_case`."""
    base = make_case(name, "gradient", n, 400, 20.0, 40.0, seed, origin=-10.0)
    if shape == "disk":
        fp: Footprint = DiskFootprint(1.0, 1.9)
    else:
        u = np.linspace(-1.0, 1.0, 41)
        U, V = np.meshgrid(u, u[::-1])
        fp = RasterFootprint(np.exp(-(U**2 + V**2) * 2.0) * (U * U + V * V < 1.0), cell=0.1)
    task = Task("targets", [Target(fp, tuple(t.position)) for t in base.task.targets])
    return Case(name, "gradient", base.grid, fp, base.positions, task, 2.0, True, "footprint")


def paper_case(name: str, law: str, n: int, seed: int) -> Case:
    """The paper's domain [−10, 10]² at spacing 0.05 (400² cells), the DF of Eq. 19 (a = σ = 1,
    R = 2 = 40 cells), switching neighbourhood R = 2."""
    return make_case(name, law, n, 400, 20.0, 40.0, seed, origin=-10.0)


def case_list(quick: bool) -> list[Case]:
    cases = [paper_case(f"paper {lw}", lw, 5, 1) for lw in LAW_NAMES]
    laws_1000 = ("switching",) if quick else LAW_NAMES
    cases += [paper_case(f"1000 agents {lw}", lw, 1000, 2) for lw in laws_1000]
    cases += [full_demand_case(f"full 1000 {lw}", lw, 1000, 400, 20.0, 40.0, 8, origin=-10.0)
              for lw in laws_1000]  # fmt: skip
    cases += [footprint_case(f"1000 {s}", s, 1000, 2) for s in ("disk", "raster")]
    sizes = (32,) if quick else (32, 128, 512)
    cases += [make_case(f"1024² {n}", "switching", n, 1024, 1024.0, 32, 3) for n in sizes]
    cases += [make_case("1024² 10000", "switching", 10000, 1024, 1024.0, 32, 4, dense=False)]
    cases += [full_demand_case("full 1024² 10000", "switching", 10000, 1024, 1024.0, 32, 9,
                               dense=False)]  # fmt: skip
    cc_laws = ("switching",) if quick else ("switching", "gradient")
    cases += [coverage_case(f"CC {n} {lw}", lw, n) for lw in cc_laws for n in sizes]
    return cases


def scaling_list(quick: bool) -> list[Case]:
    """Extra points for the scaling picture: N at 400² cells, G at 128 agents (R = 32 cells)."""
    ns = (50,) if quick else (20, 50, 200)
    out = [paper_case(f"N sweep {n}", "switching", n, 5) for n in ns]
    gs = (256,) if quick else (128, 256, 512)
    out += [make_case(f"G sweep {g}²", "switching", 128, g, float(g), 32, 6) for g in gs]
    return out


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
def dense_step(case: Case, dstar: np.ndarray, mesh, pos: np.ndarray, th: np.ndarray):
    """One control step, every agent over every cell, in plain NumPy.

    Same arithmetic as the fast path: D = Σ_i D_i, E = D* − D, J = Σ max(0, E)²ΔA,
    W = 2 max(0, E)ΔA; the gradient law u = α Σ W ∂D_i/∂p; C_i^R and ∫D_i for the switching
    rule; the potential field u = β Σ K(q − p) max(0, E)ΔA where needed (Eq. 15 through the
    one kernel definition, :func:`dfswarm.core.pfkernel.pf_weight_masked`), raised to the
    switching law's cruise speed where no demand is within R/2.
    """
    X, Y = mesh
    g = case.grid
    fp = case.footprint.resolve(min(g.dx, g.dy))  # the DF on this grid (a disk's edge width)
    area = g.cell_area
    law = case.law()

    def df(p):
        ox, oy = X - p[0], Y - p[1]
        v, vx, vy, _ = fp.evaluate(ox, oy, 0.0)
        return v, vx, vy, ox, oy, ox * ox + oy * oy

    D = np.zeros(g.shape)
    for p in pos:
        D += df(p)[0]
    E = dstar - D
    Ep = np.maximum(E, 0.0)
    cost = float(np.sum(Ep * Ep) * area)
    W = 2.0 * Ep * area
    rho = Ep * area
    n = len(pos)
    u = np.zeros((n, 2))
    mode = np.full(n, POTENTIAL, dtype=np.int8)
    if case.law_name != "potential":
        grad = law if case.law_name == "gradient" else law.gradient
        R2 = case.neighborhood**2
        for i, p in enumerate(pos):
            v, vx, vy, ox, oy, d2 = df(p)
            u[i] = grad.alpha * np.array([np.sum(vx * W), np.sum(vy * W)])
            if case.law_name == "switching":
                contribution = np.sum(np.where(d2 <= R2, E + v, 0.0)) * area
                weak = contribution <= law.gamma * np.sum(v) * area
                mode[i] = POTENTIAL if weak else GRADIENT
            else:
                mode[i] = GRADIENT
    pot = law if case.law_name == "potential" else getattr(law, "potential", None)
    cruise = getattr(law, "cruise_speed", 0.0) if case.law_name == "switching" else 0.0
    for i in np.flatnonzero(mode == POTENTIAL):
        ox, oy = X - pos[i, 0], Y - pos[i, 1]
        kk = pf_weight_masked(rho, ox * ox + oy * oy, pot.gamma_pf, pot.gamma_d)
        u[i] = pot.beta * np.array([np.sum(kk * ox), np.sum(kk * oy)])
        speed = float(np.hypot(*u[i]))
        if 0.0 < speed < cruise:  # the switching law's cruise rule: no demand within R/2
            r = case.neighborhood / 2 * (1 + 1e-12)
            if not np.any((dstar > 0.0) & (ox * ox + oy * oy < r * r)):
                u[i] *= cruise / speed
    return u, mode, cost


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


def run_case(case: Case, dense_budget_s: float, dense_cost: dict[str, float], log,
             threads: int) -> dict:  # fmt: skip
    """Time dfswarm's step on one core and on ``threads`` cores and (budget allowing) the dense
    step on the same configuration."""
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
    }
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
        mesh = case.grid.mesh()
        dstar = one.engine.desired(0, 0.0).copy()
        pos0 = one.state0.positions.copy()
        th0 = np.zeros(case.n)
        last: list = []

        def dense():
            last[:] = [dense_step(case, dstar, mesh, pos0, th0)]

        dt_ = _times(dense, reps=3, min_total=0.0, max_total=max(dense_budget_s / 5, 1.0))
        u_ref, mode_ref, cost_ref = last[0]
        dense_s = statistics.median(dt_)
        few = min(case.n, 2)  # the dense step's memory is O(G) whatever N: measured on 2 agents
        mem_dense = _peak_traced(lambda: dense_step(case, dstar, mesh, pos0[:few], th0[:few]))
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
    from ..sim.simulate import simulate

    sc = load_scenario("fig4a")
    source = "bundled fig4a scenario"
    simulate(sc, duration=10 * sc.dt, threads=threads)  # warm up
    reps = 3 if quick else 7
    runs, res = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        res = simulate(sc, threads=threads)
        runs.append(time.perf_counter() - t0)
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

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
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
    target("gradient, 1000 agents 400² ≥ 1.5e9 agent·cell/s", "1000 agents gradient",
           "updates_per_s", "/s", lambda v: v >= 1.5e9)  # fmt: skip
    for shape in ("disk", "raster"):
        target(f"{shape} footprints ≥ 3e8 agent·cell/s", f"1000 {shape}", "updates_per_s", "/s",
               lambda v: v >= 3e8)  # fmt: skip
    for case in ("1000 agents switching", "full 1000 switching", "1024² 10000",
                 "full 1024² 10000"):  # fmt: skip
        target(f"all cores ≥ 1.7× one core: {case}", case, "speedup", "×", lambda v: v >= 1.7)
    for n, lim in ((32, 0.003), (128, 0.006), (512, 0.012)):
        target(f"CoverageControl-like {n} agents, switching ≤ {lim * 1e3:.0f} ms",
               f"CC {n} switching", "fast_s", "s", lambda v, lim=lim: v <= lim)  # fmt: skip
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
        "",
    ]
    hdr = (
        f"{'case':<22}{'law':<10}{'N':>6} {'grid':>10}{'k':>4} {'E>0':>4}  {'1 core':>9} "
        f"{'(spread)':>19} {f'{th} cores':>9} {'×':>5}  {'dense':>8} {'ratio':>6}  "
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
        grid = "×".join(str(v) for v in r["grid"])
        lines.append(
            f"{r['case']:<22}{r['law']:<10}{r['n_agents']:>6} {grid:>10}{r['k']:>4.0f} "
            f"{100 * r['demand_cells']:>3.0f}%  {_fmt_s(r['fast_s']):>9} "
            f"{'(' + spread + ')':>19} {_fmt_s(r.get('all_s')):>9} {sp:>5}  "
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
def plot_scaling(res: dict, path: str | Path) -> Path:
    """Step time against N (at 400² and 1024² cells) and against G (at 128 agents), log-log,
    one core and all cores."""
    from matplotlib.figure import Figure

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
    fig = Figure(figsize=(12, 4.6))
    axes = fig.subplots(1, 2)
    th = res["threads"]
    for ax, groups, key, xlabel in (
        (axes[0], ((by_n, "400², k = 80"), (by_n_big, "1024², k = 64"),
                   (by_n_full, "full demand"), (by_n_cc, "CoverageControl-like 1024²")),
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
        ax.legend(fontsize=7)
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
    dense_cost: dict[str, float] = {}
    rows = []
    for case in case_list(quick):
        log(f"… {case.name} ({case.law_name}, N = {case.n}, {case.grid.nx}×{case.grid.ny})")
        rows.append(run_case(case, budget, dense_cost, log, th))
    res["cases"] = rows
    res["scaling"] = []
    for case in scaling_list(quick):
        log(f"… {case.name}")
        res["scaling"].append(run_case(case, budget, dense_cost, log, th))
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
