"""Missions drawn at random, so that training never sees the same one twice:
:class:`MissionGenerator` (random starts, random targets, a random demand map, seeded)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..scenario import Scenario


@dataclass(frozen=True)
class MissionGenerator:
    """``generator(i)`` is the i-th mission drawn from ``template`` (a :class:`Scenario` with
    one agent group and one task): with ``random_starts`` the agents start at uniform random
    points, with ``random_targets`` the task's targets lie at uniform random points, and
    ``demand`` > 0 adds that many disks of demand (radius and level uniform in
    ``demand_radius`` and ``demand_level``), all at least ``margin`` inside the domain. The
    same ``seed`` and ``i`` always give the same mission; different ``i`` are independent
    draws."""

    template: Scenario
    seed: int = 0
    random_starts: bool = True
    random_targets: bool = True
    demand: int = 0
    demand_radius: tuple[float, float] = (0.5, 1.5)
    demand_level: tuple[float, float] = (0.2, 1.0)
    margin: float = 1.0

    def __post_init__(self) -> None:
        if self.demand < 0:
            raise ValueError(f"demand must be >= 0 (got {self.demand})")
        (x0, x1), (y0, y1) = self.template.grid.bounds
        if not (0 <= self.margin < min(x1 - x0, y1 - y0) / 2):
            raise ValueError(f"margin must lie in [0, half the domain's side) (got {self.margin})")

    def _points(self, rng: np.random.Generator, n: int) -> np.ndarray:
        (x0, x1), (y0, y1) = self.template.grid.bounds
        m = self.margin
        return np.column_stack([rng.uniform(x0 + m, x1 - m, n), rng.uniform(y0 + m, y1 - m, n)])

    def __call__(self, index: int) -> Scenario:
        """The mission number ``index``."""
        from ...core.tasks import DiskRegion

        sc = self.template
        rng = np.random.default_rng([int(self.seed), int(index)])
        groups = list(sc.agents)
        if self.random_starts:
            g = groups[0]
            groups[0] = dataclasses.replace(g, positions=self._points(rng, len(g.positions)))
        task = sc.tasks[0]
        targets = list(task.targets)
        if self.random_targets and targets:
            pts = self._points(rng, len(targets))
            targets = [dataclasses.replace(t, position=(float(p[0]), float(p[1])))
                       for t, p in zip(targets, pts, strict=True)]  # fmt: skip
        regions = list(task.regions)
        if self.demand:
            c = self._points(rng, self.demand)
            r = rng.uniform(*self.demand_radius, self.demand)
            lv = rng.uniform(*self.demand_level, self.demand)
            regions += [DiskRegion((float(p[0]), float(p[1])), float(a), float(b))
                        for p, a, b in zip(c, r, lv, strict=True)]  # fmt: skip
        task = dataclasses.replace(task, targets=targets, regions=regions)
        return dataclasses.replace(sc, agents=groups, tasks=[task], name=f"{sc.name}#{index}")
