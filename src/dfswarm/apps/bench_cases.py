"""The missions ``dfswarm bench`` times: each one a :class:`Scenario` a user could write.

Every case is a seeded mission (grid, one group of agents with one footprint, one task, a law
with its defaults unless the case says otherwise, the scenario's defaults for dt, duration and
recording), timed by :mod:`dfswarm.apps.bench` through ``simulate()`` and ``Simulator.step``.
The CoverageControl-like cases are CoverageControl's own default world
(:func:`dfswarm.mission.worlds.coverage_control_world`: 32 un-normalised Gaussian features
summed and scaled to a peak of 1 as CoverageControl does, robots uniform in the square, 5 m/s,
steps of 1 s, 200 s) with the switching or gradient law at its default settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.footprints import DiskFootprint, Footprint, GaussianFootprint, RasterFootprint
from ..core.grid import Grid
from ..core.tasks import RasterRegion, Target, Task
from ..sim.laws import DF_LAWS, make_law
from ..sim.scenario import AgentGroup, Scenario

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
    mission: Scenario | None = None  # the whole mission, where built elsewhere (a world)

    @property
    def n(self) -> int:
        return len(self.positions)

    @property
    def k(self) -> float:
        """Window width in cells, 2·support/h."""
        return 2.0 * self.footprint.support / min(self.grid.dx, self.grid.dy)

    def law(self):
        """The case's law (its defaults, the neighbourhood of the case)."""
        return make_law(self.law_name, neighborhood=self.neighborhood)

    def scenario(self) -> Scenario:
        """The mission (dt 0.05 s and 1,000 steps unless the case is a world of its own)."""
        if self.mission is not None:
            return self.mission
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
    """A smooth seeded test map (positive everywhere): ``n_features`` Gaussian bumps with centres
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
    """CoverageControl's default world (``cells``² cells of 1 m, 32 Gaussian features, ``n``
    robots placed as CoverageControl places them, 5 m/s, 200 steps of 1 s), drawn from
    ``seed``, as the mission :meth:`GaussianWorld.scenario` makes of it: the map as D*, a
    Gaussian footprint of σ 16 m cut at 32 m, ``law`` with its default settings."""
    from ..mission.worlds import coverage_control_world

    world = coverage_control_world(n, seed, size=cells)
    sc = world.scenario(law=law)
    group, task = sc.agents[0], sc.tasks[0]
    fp = next(iter(group.task_footprints(task.name).values()))
    lw = sc.laws()[0]
    hood = float(getattr(lw, "neighborhood", fp.support))
    return Case(name, law, sc.grid, fp, np.asarray(sc.initial_positions, float), task, hood,
                dense, "coverage", mission=sc)  # fmt: skip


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
    task = Task("targets", [Target(fp, (t.position[0], t.position[1])) for t in base.task.targets])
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
    if not quick:  # the largest: last, so that its memory is not counted in another case's RSS
        cases += [full_demand_case("full 4096² 100000", "switching", 100_000, 4096, 4096.0, 32,
                                   11, dense=False)]  # fmt: skip
    return cases


def scaling_list(quick: bool) -> list[Case]:
    """Extra points for the scaling picture: N at 400² cells, G at 128 agents (R = 32 cells)."""
    ns = (50,) if quick else (20, 50, 200)
    out = [paper_case(f"N sweep {n}", "switching", n, 5) for n in ns]
    gs = (256,) if quick else (128, 256, 512)
    out += [make_case(f"G sweep {g}²", "switching", 128, g, float(g), 32, 6) for g in gs]
    return out
