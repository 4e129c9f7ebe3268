"""The classical baselines per step, beside CoverageControl's CVT controllers, in one process.

Two worlds:

* the paper's domain: bundled ``fig6`` (Example 2: five agents, 400² cells of 0.05 m, 40 s of
  0.05 s steps), every agent limited to 1 m/s (CoverageControl needs a speed limit; the
  scenario has none);
* CoverageControl's default world (:func:`dfswarm.mission.worlds.coverage_control_world`:
  1024² cells of 1 m, 32 Gaussian features, robots uniform in the square, 5 m/s, 200 steps of
  1 s), with 32, 128 and 512 robots.

On each, from the same start: dfswarm's ``lloyd`` (as it is, an agent whose cell holds no demand
heading for its cell's geometric centroid as in CoverageControl, and with ``lloyd_empty =
"stay"``, waiting), ``assignment``, ``ergodic``
and the paper's ``switching`` law, each a full :meth:`Simulator.step` on one thread; and,
where ``coverage-control`` is installed, its ``ClairvoyantCVT`` and ``DecentralizedCVT``
(``ComputeActions`` + ``StepActions``), given the same map (dfswarm's D* for the paper's
domain; the same features, drawn by CoverageControl itself in float32, for its world).

Reported: the median step time (every step of the run; the first, which compiles, left out),
its ratio to ClairvoyantCVT's, and the final configuration's locational cost H =
Σ ∫_{V_i} ‖q − p_i‖² D* dq (dfswarm's) with CoverageControl's own ``GetObjectiveValue()``
beside it, and dfswarm's J. A run whose first steps say it would take longer than
``--budget`` seconds is cut there: its step time stands, its final values do not.

The process is pinned to one CPU and OpenMP to one thread: "one core" for both libraries.

    python benchmarks/bench_baselines.py              # everything (~15 min on a quiet core)
    python benchmarks/bench_baselines.py --quick      # 32 robots, 60 steps, paper's domain 200
    python benchmarks/bench_baselines.py --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
import types
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before CoverageControl's OpenMP starts

import numpy as np

import dfswarm as dfs
from dfswarm.apps.bench_table import processor_name
from dfswarm.core.voronoi import locational_cost
from dfswarm.mission.worlds import coverage_control_world
from dfswarm.sim.laws import LloydLaw, make_law

LAWS: dict[str, Any] = {
    "lloyd": "lloyd",
    "lloyd (lloyd_empty = stay)": LloydLaw(lloyd_empty="stay"),
    "assignment": "assignment",
    "ergodic": "ergodic",
    "switching": "switching",
}
CC_CONTROLLERS = ("ClairvoyantCVT", "DecentralizedCVT")


def coverage_control() -> tuple[Any, str]:
    """CoverageControl's compiled core, or None and why not."""
    try:
        import torchvision  # noqa: F401
    except ImportError:  # its package imports torchvision and never uses it
        sys.modules.setdefault("torchvision", types.ModuleType("torchvision"))
    try:
        from coverage_control import _core
    except ImportError as e:
        return None, f"coverage-control is not installed ({e})"
    _core.CudaUtils.SetUseCuda(False)
    return _core, ""


@dataclasses.dataclass
class Row:
    world: str
    robots: int
    controller: str
    step_ms: float
    step_min_ms: float
    step_max_ms: float
    steps: int
    finished: bool
    H: float | None = None
    cc_objective: float | None = None
    J: float | None = None
    ratio: float | None = None


@dataclasses.dataclass
class World:
    """One comparison: a dfswarm mission and how to hand the same world to CoverageControl."""

    name: str
    scenario: dfs.Scenario
    phi: np.ndarray  # D* on the grid: the density of H
    steps: int
    cc_system: Any = None  # (core, light) -> (params, factory(positions) -> CoverageSystem)


def _light(p) -> None:
    """Parameters for scoring only: the robots' maps are not kept up to date (its objective
    reads the world map). CoverageControl still gives every robot three maps of the world's
    size (6 GB for 512 robots on 1024²; smaller ones crash it), so one scorer at a time."""
    p.pUpdateRobotMap = p.pUpdateSensorView = False


def paper_world(steps: int) -> World:
    base = dfs.load_scenario("fig6")
    groups = [dataclasses.replace(g, max_speed=1.0) for g in base.agents]
    sc = dataclasses.replace(base, agents=groups, duration=steps * base.dt)
    phi = sc.fields(sc.initial_positions).desired[0]
    (x0, _), (y0, _) = sc.grid.bounds

    def cc(core, light=False):
        p = core.Parameters()
        p.pWorldMapSize, p.pResolution = sc.grid.nx, sc.grid.dx
        p.pRobotMapSize = p.pWorldMapSize
        p.pNumRobots, p.pTimeStep, p.pMaxRobotSpeed = sc.n_agents, sc.dt, 1.0
        p.pCommunicationRange = (sc.grid.bounds[0][1] - x0) / 8  # its default's share of Q
        if light:
            _light(p)
        idf = core.WorldIDF(p, np.asarray(phi, np.float32))

        def system(pos):
            pts = core.PointVector([np.array(q, float) - (x0, y0) for q in pos])
            return core.CoverageSystem(p, idf, pts)

        return p, system

    return World("paper (fig6)", sc, phi, steps, cc)


def cc_default_world(robots: int, steps: int, seed: int) -> World:
    w = coverage_control_world(robots, seed)
    sc = w.scenario("lloyd", duration=steps * w.dt)

    def cc(core, light=False):
        p = core.Parameters()
        p.pNumRobots = robots
        if light:
            _light(p)
        feats = zip(w.means, w.sigmas, w.peaks, strict=True)
        bnd = core.BNDVector(
            [core.BivariateNormalDistribution(np.array(m), float(s), float(k)) for m, s, k in feats]
        )

        def system(pos):
            return core.CoverageSystem(p, bnd, core.PointVector([np.array(q, float)
                                                                 for q in pos]))  # fmt: skip

        return p, system

    return World(f"CoverageControl 1024² (seed {seed})", sc, w.importance(), steps, cc)


class Runner:
    """One controller on one world, stepped by :func:`lockstep`."""

    def __init__(self, world: World, controller: str) -> None:
        self.world, self.controller = world, controller
        self.wall: list[float] = []
        self.cut = False

    def step(self) -> None:
        raise NotImplementedError

    def positions(self) -> np.ndarray:
        raise NotImplementedError

    def row(self) -> Row:
        w = self.wall[1:] or self.wall  # the first step compiles (dfswarm), builds caches (both)
        return Row(self.world.name, self.world.scenario.n_agents, self.controller,
                   1e3 * statistics.median(w), 1e3 * min(w), 1e3 * max(w), len(self.wall),
                   not self.cut)  # fmt: skip


class DfswarmRunner(Runner):
    def __init__(self, world: World, name: str, law: Any) -> None:
        super().__init__(world, f"dfswarm {name}")
        law = make_law(law) if isinstance(law, str) else law
        self.sim = dfs.Simulator(world.scenario, law, threads=1)
        self.state = self.sim.reset()

    def step(self) -> None:
        self.state, _ = self.sim.step(self.state)

    def positions(self) -> np.ndarray:
        return np.asarray(self.state.positions)


class CoverageControlRunner(Runner):
    def __init__(self, world: World, core, name: str) -> None:
        super().__init__(world, f"CoverageControl {name}")
        params, system = world.cc_system(core)
        self.env = system(world.scenario.initial_positions)
        self.alg = getattr(core, name)(params, self.env)
        (x0, _), (y0, _) = world.scenario.grid.bounds
        self.shift = np.array([x0, y0])

    def step(self) -> None:
        self.alg.ComputeActions()
        if self.env.StepActions(self.alg.GetActions()):
            raise RuntimeError(f"{self.controller}: CoverageControl refused the actions")

    def positions(self) -> np.ndarray:
        return np.array(self.env.GetRobotPositions()) + self.shift


def lockstep(runners: list[Runner], steps: int, budget: float) -> None:
    """Step every runner once per round, in turn (the order rotating): they share the machine's
    load as it comes and goes. A runner whose median step says that ``steps`` would exceed
    ``budget`` seconds stops there."""
    for k in range(steps):
        for i in range(len(runners)):
            r = runners[(i + k) % len(runners)]
            if r.cut:
                continue
            t0 = time.perf_counter()
            r.step()
            r.wall.append(time.perf_counter() - t0)
            if k >= 2 and statistics.median(r.wall[1:]) * steps > budget:
                r.cut = True


def _nudged(pos: np.ndarray, grid) -> np.ndarray:
    """The agents as CoverageControl places them (kept 1e-4 m inside the map), no two on one
    spot (that stops its Voronoi construction with a C++ abort): a repeated place moves by
    1e-6 m per repeat, which changes no locational cost that is printed."""
    (lo_x, hi_x), (lo_y, hi_y) = grid.bounds
    eps = 1e-4  # CoverageControl's kLargeEps
    p = np.column_stack([np.clip(pos[:, 0], lo_x + eps, hi_x - eps),
                         np.clip(pos[:, 1], lo_y + eps, hi_y - eps)])  # fmt: skip
    seen: dict[tuple[float, float], int] = {}
    for i, q in enumerate(map(tuple, np.round(p, 9))):
        k = seen[q] = seen.get(q, -1) + 1
        p[i, 0] += 1e-6 * k if p[i, 0] < hi_x - 1.0 else -1e-6 * k
    return p


def compare(world: World, core, budget: float, log) -> list[Row]:
    """ClairvoyantCVT and every dfswarm law in lockstep; then DecentralizedCVT alone (one
    CoverageControl system at a time: they are large); every final configuration scored."""
    found: list[tuple[Row, np.ndarray]] = []

    def run(runners: list[Runner]) -> None:
        lockstep(runners, world.steps, budget)
        found.extend((r.row(), r.positions()) for r in runners)

    first: list[Runner] = [DfswarmRunner(world, n, law) for n, law in LAWS.items()]
    if core is not None:
        first.insert(0, CoverageControlRunner(world, core, "ClairvoyantCVT"))
    run(first)
    del first  # free CoverageControl's system before the next
    if core is not None:
        run([CoverageControlRunner(world, core, "DecentralizedCVT")])
    scorer = None
    if core is not None:
        _, system = world.cc_system(core, light=True)
        scorer = system(world.scenario.initial_positions)
    sc = world.scenario
    rows = []
    for row, pos in found:
        if row.finished:
            row.H = locational_cost(sc.grid, pos, world.phi)
            row.J = sc.cost(pos)
            if scorer is not None:
                shift = np.array([sc.grid.bounds[0][0], sc.grid.bounds[1][0]])
                cc_pos = _nudged(pos, sc.grid) - shift
                scorer.SetGlobalRobotPositions(core.PointVector([q for q in cc_pos]))
                row.cc_objective = float(scorer.GetObjectiveValue())
        rows.append(row)
        log(row)
    ref = next((r.step_ms for r in rows if r.controller.endswith("ClairvoyantCVT")), None)
    for r in rows:
        r.ratio = None if ref is None else r.step_ms / ref
    return rows


def machine() -> dict[str, Any]:
    cpu = processor_name()
    return {"cpu": cpu, "cpus_used": len(os.sched_getaffinity(0)), "python":
            platform.python_version(), "load_average": list(os.getloadavg())}  # fmt: skip


def _g(x: float | None, fmt: str = ".4g") -> str:
    return "—" if x is None else format(x, fmt)


def table(rows: list[Row]) -> str:
    out = ["| world | N | controller | step [ms] | × ClairvoyantCVT | final H | "
           "CoverageControl's objective | final J |",
           "|---|---:|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        cut = "" if r.finished else f" (cut after {r.steps} steps)"
        out.append(f"| {r.world} | {r.robots} | {r.controller}{cut} | {r.step_ms:.3g} | "
                   f"{_g(r.ratio, '.2f')} | {_g(r.H)} | {_g(r.cc_objective)} | "
                   f"{_g(r.J)} |")  # fmt: skip
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="32 robots, 60 steps")
    ap.add_argument("--robots", default="32,128,512", help="robot counts on the 1024² world")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=400.0,
                    help="seconds a run may take before it is cut (default 400)")  # fmt: skip
    ap.add_argument("--json", type=Path, help="also write the rows and the machine here")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    core, why = coverage_control()
    beside = "CoverageControl: ClairvoyantCVT and DecentralizedCVT beside dfswarm"
    print(f"CoverageControl: skipped, {why}" if core is None else beside, flush=True)
    robots = [32] if args.quick else [int(n) for n in args.robots.split(",")]
    steps = 60 if args.quick else 200
    info = machine()
    print(f"{info['cpu']}, {info['cpus_used']} core; load average {info['load_average']}")

    def log(r: Row) -> None:
        cut = "" if r.finished else " (cut)"
        print(f"  {r.world}, N = {r.robots}: {r.controller}: {r.step_ms:.3g} ms a step{cut}; "
              f"H {_g(r.H)}; J {_g(r.J)}", flush=True)  # fmt: skip

    rows = compare(paper_world(200 if args.quick else 800), core, args.budget, log)
    for n in robots:
        rows += compare(cc_default_world(n, steps, args.seed), core, args.budget, log)
    info["load_average_at_end"] = list(os.getloadavg())
    print()
    print(table(rows))
    print(f"\n{info['cpu']}, one core; load average {info['load_average']} at the start, "
          f"{info['load_average_at_end']} at the end")  # fmt: skip
    if args.json:
        doc = {"machine": info, "rows": [dataclasses.asdict(r) for r in rows]}
        args.json.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
