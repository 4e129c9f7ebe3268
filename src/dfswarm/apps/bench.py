"""``dfswarm bench``: dfswarm's control step against a dense reference step, in one run.

A *step* is one full control step of the time loop: splat every agent's DF, form E = D* − D
and J, run the law for every agent, integrate (Eq. 1, clipped to Q). dfswarm's step is
:meth:`Engine.evaluate` + ``law.step`` exactly as :func:`dfswarm.simulate` runs them. The
dense reference step (:func:`dense_step`) does the same arithmetic the plain way: every agent
over every cell of the grid, in NumPy. Both start from the same seeded configuration in every
repetition, and their commands are compared (the check column).

Timing: ``time.perf_counter``, compiled kernels warmed up first, the median of several
repetitions (the spread is reported); the process is pinned to one CPU for the run. Memory:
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

from ..core.engine import Engine, Slot
from ..core.footprints import GaussianFootprint
from ..core.grid import Grid
from ..core.tasks import Target, Task
from ..sim.laws import GRADIENT, LAWS, POTENTIAL, PotentialLaw, make_law

LAW_NAMES = LAWS
DT = 0.05


# ------------------------------------------------------------------ configurations
@dataclass
class Case:
    """One benchmark configuration: grid, DF, agents, targets and law (seeded)."""

    name: str
    law_name: str
    grid: Grid
    footprint: GaussianFootprint
    positions: np.ndarray
    targets: np.ndarray
    neighborhood: float
    dense: bool = True

    @property
    def n(self) -> int:
        return len(self.positions)

    @property
    def k(self) -> float:
        """Window width in cells, 2·support/h."""
        return 2.0 * self.footprint.support / min(self.grid.dx, self.grid.dy)

    def law(self):
        return make_law(self.law_name, neighborhood=self.neighborhood)

    def task(self) -> Task:
        return Task("targets", [Target(self.footprint, tuple(p)) for p in self.targets])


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
    pos = grid.clip(np.concatenate([on, off]))
    return Case(name, law, grid, fp, pos, targets, R, dense)


def paper_case(name: str, law: str, n: int, seed: int) -> Case:
    """The paper's domain [−10, 10]² at spacing 0.05 (400² cells), the DF of Eq. 19 (a = σ = 1,
    R = 2 = 40 cells), switching neighbourhood R = 2."""
    return make_case(name, law, n, 400, 20.0, 40.0, seed, origin=-10.0)


def case_list(quick: bool) -> list[Case]:
    cases = [paper_case(f"paper {lw}", lw, 5, 1) for lw in LAW_NAMES]
    laws_1000 = ("switching",) if quick else LAW_NAMES
    cases += [paper_case(f"1000 agents {lw}", lw, 1000, 2) for lw in laws_1000]
    sizes = (32,) if quick else (32, 128, 512)
    cases += [make_case(f"1024² {n}", "switching", n, 1024, 1024.0, 32, 3) for n in sizes]
    cases += [make_case("1024² 10000", "switching", 10000, 1024, 1024.0, 32, 4, dense=False)]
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
    """dfswarm's step on a case, as :func:`dfswarm.simulate` runs it."""

    def __init__(self, case: Case) -> None:
        self.case = case
        self.engine = Engine(case.grid, [case.task()], reuse_buffers=True)
        self.engine.bind([Slot(a, 0, case.footprint) for a in range(case.n)])
        self.law = case.law()
        self.state = self.law.init(case.n)
        self.agents = np.arange(case.n)
        self.pf_methods: set[str] = set()

    def __call__(self, pos: np.ndarray, th: np.ndarray):
        fs = self.engine.evaluate(pos, th, 0.0)
        u, turn, st = self.law.step(self.state, fs, self.agents)
        if self.engine.last_pf_method:
            self.pf_methods.add(self.engine.last_pf_method)
            self.engine.last_pf_method = ""
        return self.case.grid.clip(pos + DT * u), th + DT * turn, u, st.mode, fs.cost


# ------------------------------------------------------------------ the dense reference step
def dense_step(case: Case, dstar: np.ndarray, mesh, pos: np.ndarray, th: np.ndarray):
    """One control step, every agent over every cell, in plain NumPy (Gaussian DFs).

    Same arithmetic as the fast path: D = Σ_i D_i, E = D* − D, J = Σ max(0, E)²ΔA,
    W = 2 max(0, E)ΔA; the gradient law u = α 2/σ² Σ W D_i (q − p); C_i^R and ∫D_i for the
    switching rule; the potential field u = β Σ K(q − p) max(0, E)ΔA where needed.
    """
    X, Y = mesh
    fp, g = case.footprint, case.grid
    a, inv = fp.amplitude, 1.0 / fp.sigma**2
    radius = math.inf if fp.radius is None else fp.radius
    lim = radius**2 if radius < fp.support else fp.support**2
    area = g.cell_area
    law = case.law()

    def df(p):
        ox, oy = X - p[0], Y - p[1]
        d2 = ox * ox + oy * oy
        return np.where(d2 < lim, a * np.exp(-d2 * inv), 0.0), ox, oy, d2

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
            v, ox, oy, d2 = df(p)
            vw = v * W
            u[i] = grad.alpha * 2.0 * inv * np.array([np.sum(vw * ox), np.sum(vw * oy)])
            if case.law_name == "switching":
                contribution = np.sum(np.where(d2 <= R2, E + v, 0.0)) * area
                weak = contribution <= law.gamma * np.sum(v) * area
                mode[i] = POTENTIAL if weak else GRADIENT
            else:
                mode[i] = GRADIENT
    pot = law if case.law_name == "potential" else getattr(law, "potential", None)
    for i in np.flatnonzero(mode == POTENTIAL):
        ox, oy = X - pos[i, 0], Y - pos[i, 1]
        d2 = ox * ox + oy * oy
        with np.errstate(divide="ignore", invalid="ignore"):
            kk = np.where(
                d2 > 0, pot.gamma_pf * rho / (np.sqrt(d2) * (pot.gamma_d + pot.gamma_pf**2 * d2)), 0
            )
        u[i] = pot.beta * np.array([np.sum(kk * ox), np.sum(kk * oy)])
    turn = np.zeros(n)
    pf = mode == POTENTIAL
    if pf.any():
        turn[pf] = pot.turn(th[pf], u[pf]) if hasattr(pot, "turn") else 0.0
    return g.clip(pos + DT * u), th + DT * turn, u, mode, cost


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
def run_case(case: Case, dense_budget_s: float, dense_cost: dict[str, float], log) -> dict:
    """Time dfswarm's step and (budget allowing) the dense step on the same configuration."""
    pos0 = case.positions.copy()
    th0 = np.zeros(case.n)
    t_setup = time.perf_counter()
    fast = FastStep(case)
    fast(pos0, th0)  # compiles (first case) and fills the static D* cache
    setup_s = time.perf_counter() - t_setup
    ft = _times(lambda: fast(pos0, th0), reps=7, min_total=0.3, max_total=10.0)
    _, _, u_fast, mode_fast, cost_fast = fast(pos0, th0)
    mem_fast = _peak_traced(lambda: fast(pos0, th0))
    fast_s = statistics.median(ft)
    G = case.grid.size
    row: dict[str, Any] = {
        "case": case.name,
        "law": case.law_name,
        "n_agents": case.n,
        "grid": list(case.grid.shape),
        "cells": G,
        "k": round(case.k, 2),
        "fast_s": fast_s,
        "fast_min_s": min(ft),
        "fast_max_s": max(ft),
        "fast_reps": len(ft),
        "setup_s": setup_s,
        "updates_per_s": case.n * case.k**2 / fast_s,
        "mem_fast_traced_mb": mem_fast,
        "modes": {
            "gradient": int(np.sum(mode_fast == GRADIENT)),
            "potential": int(np.sum(mode_fast == POTENTIAL)),
        },
        "pf_method": ",".join(sorted(fast.pf_methods)) or "-",
        "cost": cost_fast,
    }
    # the dense reference, unless its estimated time is past the budget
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
        dstar = fast.engine.desired(0, 0.0).copy()
        last: list = []

        def dense():
            last[:] = [dense_step(case, dstar, mesh, pos0, th0)]

        dt_ = _times(dense, reps=3, min_total=0.0, max_total=max(dense_budget_s / 5, 1.0))
        _, _, u_ref, mode_ref, cost_ref = last[0]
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


# ------------------------------------------------------------------ profiles and limits
def profile_step(case: Case) -> dict[str, Any]:
    """Where a step's time goes (medians, s): splat, error pass, local integrals, potential."""
    fast = FastStep(case)
    eng, pos, th = fast.engine, case.positions.copy(), np.zeros(case.n)
    fast(pos, th)
    fs = eng.evaluate(pos, th, 0.0)
    agents = np.arange(case.n)
    loc = fs.local(agents, case.neighborhood)
    pf = (
        agents[np.asarray(case.law().modes(loc)) == POTENTIAL]
        if case.law_name == "switching"
        else agents
    )
    current = np.zeros(case.grid.shape)

    def splat():
        current.fill(0.0)
        for grp in eng.groups:
            eng.splat(grp.footprint, pos[grp.agents], th[grp.agents], out=current)

    pot = PotentialLaw()
    parts = {
        "splat": lambda: splat(),
        "evaluate (splat + E, J, W, ρ)": lambda: eng.evaluate(pos, th, 0.0),
        "local integrals (−∂J/∂p, C_i^R, ∫D_i)": lambda: fs.local(agents, case.neighborhood),
        f"potential field ({len(pf)} agents)": lambda: fs.potential(pf, pot.gamma_pf, pot.gamma_d),
        "whole step": lambda: fast(pos, th),
    }
    out: dict[str, Any] = {}
    for name, fn in parts.items():
        eng.last_pf_method = ""
        fn()
        out[name] = statistics.median(_times(fn, reps=5, min_total=0.2, max_total=5.0))
        if name.startswith("potential"):
            out["potential field method"] = eng.last_pf_method or "-"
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


def fig4a_wall(quick: bool) -> dict[str, Any]:
    """Wall time of the bundled Figure 4a simulation, JIT warmed up first."""
    from ..mission.load import load_scenario
    from ..sim.simulate import simulate

    sc = load_scenario("fig4a")
    source = "bundled fig4a scenario"
    simulate(sc, duration=10 * sc.dt)  # warm up
    reps = 2 if quick else 5
    runs, res = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        res = simulate(sc)
        runs.append(time.perf_counter() - t0)
    return {
        "source": source,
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
def check_targets(rows: list[dict], fig: dict) -> list[dict[str, Any]]:
    by = {r["case"]: r for r in rows}
    out = []
    for lw in LAW_NAMES:
        r = by.get(f"1000 agents {lw}")
        if r and r.get("ratio"):
            out.append(
                _target(f"≥100× dense, 1000 agents, {lw}", r["ratio"], "×", r["ratio"] >= 100)
            )
    r = by.get("1000 agents switching")
    if r:
        u = r["updates_per_s"]
        out.append(_target("≥5e8 agent·cell/s, switching, 1000 agents", u, "/s", u >= 5e8))
    r = by.get("1024² 10000")
    if r:
        out.append(
            _target("10,000 agents 1024²: step < 0.25 s", r["fast_s"], "s", r["fast_s"] < 0.25)
        )
        m = r["rss_peak_mb"]
        out.append(
            _target("10,000 agents 1024²: memory < 2 GB (process peak RSS)", m, "MB", m < 2048)
        )
    out.append(_target("Figure 4a simulation < 1 s", fig["wall_s"], "s", fig["wall_s"] < 1.0))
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
    lines = [
        "dfswarm bench — one CPU core, medians of repeated steps (spread: min–max)",
        f"machine: {m['cpu']}, {m['logical_cpus']} logical CPUs, {m['platform']}",
        f"python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, numba {m['numba']}; "
        f"env {m['env']}; load average at start {m['load_average_at_start']}",
        "memory: traced = tracemalloc peak of one dfswarm step (NumPy arrays only; the dense "
        "step's, O(G), is in the JSON); RSS = process peak ru_maxrss so far",
        "",
    ]
    hdr = (
        f"{'case':<24}{'law':<10}{'N':>6} {'grid':>10}{'k':>5}  {'dfswarm':>10} "
        f"{'(spread)':>19}  {'dense':>9}  {'ratio':>8}  {'agent·cell/s':>12}  "
        f"{'traced MB':>9} {'RSS MB':>7}  {'modes G/P':>11}  {'PF':>6}  check"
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
        grid = "×".join(str(v) for v in r["grid"])
        lines.append(
            f"{r['case']:<24}{r['law']:<10}{r['n_agents']:>6} {grid:>10}{r['k']:>5.0f}  "
            f"{_fmt_s(r['fast_s']):>10} {'(' + spread + ')':>19}  {_fmt_s(r.get('dense_s')):>9}  "
            f"{ratio:>8}  {r['updates_per_s']:>12.2e}  {r['mem_fast_traced_mb']:>9.1f} "
            f"{r['rss_peak_mb']:>7.0f}  {r['modes']['gradient']:>5}/{r['modes']['potential']:<5}  "
            f"{r['pf_method']:>6}  {chk}"
        )
    f = res["fig4a"]
    lines += [
        "",
        f"Figure 4a simulation ({f['source']}): {f['steps']} steps, {f['n_agents']} agents, "
        f"{'×'.join(map(str, f['grid']))} cells: {f['wall_s']:.3f} s wall "
        f"(median of {f['reps']}, {f['wall_min_s']:.3f}–{f['wall_max_s']:.3f} s; JIT warmed up); "
        f"potential field by {f['pf_methods']}",
        "",
        "Where the time goes (median s per call):",
    ]
    for name, prof in res["profiles"].items():
        lines.append(f"  {name}:")
        for part, v in prof.items():
            lines.append(f"    {part:<42} {_fmt_s(v) if isinstance(v, float) else v}")
    lines += ["", "Machine floors measured in this run (median s):"]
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
    """Step time against N (at 400² cells) and against G (at 128 agents), log-log."""
    from matplotlib.figure import Figure

    from ..output.plot import save_figure

    rows = res["cases"] + res.get("scaling", [])
    sw = [r for r in rows if r["law"] == "switching"]

    def series(prefixes: tuple[str, ...], key: str) -> list[dict]:
        return sorted((r for r in sw if r["case"].startswith(prefixes)), key=lambda r: r[key])

    by_n = series(("paper ", "1000 agents ", "N sweep "), "n_agents")
    by_n_big = series(("1024² ",), "n_agents")
    by_g = series(("G sweep ",), "cells")
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    for ax, series, key, xlabel in (
        (axes[0], ((by_n, "400² cells, k = 80"), (by_n_big, "1024² cells, k = 64")), "n_agents",
         "agents N"),
        (axes[1], ((by_g, "128 agents, k = 64"),), "cells", "grid cells G"),
    ):  # fmt: skip
        for pts, label in series:
            if not pts:
                continue
            x = [r[key] for r in pts]
            ax.loglog(x, [r["fast_s"] for r in pts], "o-", label=f"dfswarm, {label}")
            dense = [(r[key], r["dense_s"]) for r in pts if r.get("dense_s")]
            if dense:
                ax.loglog(*zip(*dense, strict=True), "s--", label=f"dense reference, {label}")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("switching step time (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"dfswarm bench, one core of {res['machine']['cpu']}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path, dpi=120)


# ------------------------------------------------------------------ entry point
def _pin_one_cpu():
    """Pin this process to one CPU (restored afterwards): timings are for one core."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    old = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(old)})
    return old


def run(quick: bool = False, log=print) -> dict:
    """Run the benchmark and return its results (no printing of the table)."""
    t0 = time.perf_counter()
    res: dict[str, Any] = {"quick": quick, "machine": machine_info()}
    old = _pin_one_cpu()
    res["machine"]["pinned_cpu"] = None if old is None else min(old)
    try:
        budget = 8.0 if quick else 40.0
        dense_cost: dict[str, float] = {}
        rows = []
        for case in case_list(quick):
            log(f"… {case.name} ({case.law_name}, N = {case.n}, {case.grid.nx}×{case.grid.ny})")
            rows.append(run_case(case, budget, dense_cost, log))
        res["cases"] = rows
        res["scaling"] = []
        for case in scaling_list(quick):
            log(f"… {case.name}")
            res["scaling"].append(run_case(case, budget, dense_cost, log))
        log("… Figure 4a simulation")
        res["fig4a"] = fig4a_wall(quick)
        log("… profiles")
        prof = [paper_case("1000 agents", "switching", 1000, 2)]
        prof.append(make_case("10000 agents 1024²", "switching", 10000, 1024, 1024.0, 32, 4))
        res["profiles"] = {
            f"{c.name} switching step ({c.grid.nx}² cells)": profile_step(c) for c in prof
        }
        res["limits"] = machine_limits((400, 1024))
        res["targets"] = check_targets(rows, res["fig4a"])
    finally:
        if old is not None:
            os.sched_setaffinity(0, old)
    res["total_s"] = time.perf_counter() - t0
    return res


def main(json_out: bool = False, plot: str | None = None, quick: bool = False) -> dict:
    """``dfswarm bench``: run, print the table (or JSON with ``json_out``), optionally plot."""
    log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if json_out else print
    res = run(quick=quick, log=log)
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
