"""The fields of one instant, and the per-agent questions the laws ask of them.

:class:`FieldState` is what :meth:`dfswarm.core.engine.Engine.evaluate` returns: D, D*, E and
J of every task, and the laws' questions for any set of agents — −∂J/∂p_i (Eq. 8), C_i^R and
∫D_i (Eq. 16), the potential-field integral (Eq. 15) — answered by the engine's kernels (or
densely, on the reference backend). It is the global implementation of
:class:`dfswarm.core.fields.Fields`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import disk_rows, kernels, window
from .binding import Local
from .footprints import GAUSSIAN, NO_KERNEL, Footprint
from .grid import Grid
from .jit import use_threads

if TYPE_CHECKING:
    from .engine import Engine


class FieldState:
    """The fields of one instant and the per-agent questions the laws ask of them (the global
    implementation of :class:`dfswarm.core.fields.Fields`)."""

    def __init__(self, engine: Engine, pos, th, t, current: list[np.ndarray], todo=None):
        self.engine = engine
        # local(descent=False) is cheaper than local() on the kernels only
        self.descent_optional = engine.backend == "fast"
        self.positions = pos
        self.headings = th
        self.time = t
        self.current = current
        self.desired = [engine.desired(k, t) for k in range(len(engine.tasks))]
        area = engine.grid.cell_area
        self._w: dict[int, np.ndarray] = {}
        self._rho: dict[int, np.ndarray] = {}
        self.need: list[np.ndarray] = []  # per task: flat cells where D* > 0 (fast backend)
        self.positive: list[int] = []  # per task: cells with ρ > 0 (fast backend)
        # per task: (cells with ρ > 0 per tile, (tiles along x, along y)), tile size)
        self.positive_tiles: list[tuple[np.ndarray, int]] = []
        # per task: (stamp, tiles recomputed, tile size) when ρ is a reused buffer, else None
        self.changed: list[tuple | None] = []
        if engine.backend == "fast":
            tiles = engine.tiles
            n_tiles = tiles.total if todo is None else int(np.count_nonzero(todo))
            use_threads(engine.threads, tiles.size**2 * n_tiles)
            self.error, costs = [], []
            for k, (d, c) in enumerate(zip(self.desired, current, strict=True)):
                self.need.append(engine.need_cells(k, d))
                buf, j, npos, done = engine.error_fields(k, d, c, self.need[k], todo)
                reused = engine.reuse_buffers
                self.changed.append((engine.stamp, done, tiles.size) if reused else None)
                self.error.append(buf.E)
                self._w[k], self._rho[k] = buf.W, buf.rho
                self.positive.append(npos)
                self.positive_tiles.append((buf.Pt.reshape(tiles.nt), tiles.size))
                costs.append(j)
            self.task_cost = np.array(costs)
        else:
            self.error = [d - c for d, c in zip(self.desired, current, strict=True)]
            self.task_cost = np.array(
                [
                    _weighted_sum(task.penalty.value(e), s) * area
                    for task, e, s in zip(engine.tasks, self.error, engine.sigma, strict=True)
                ]
            )
        self.cost = float(np.dot([t.weight for t in engine.tasks], self.task_cost))

    def descent_weight(self, k: int) -> np.ndarray:
        """W_k = f_k′(E_k) σ_k ΔA, so that Σ ∂D_i/∂p · W_k = −∂J_k/∂p_i."""
        if k not in self._w:
            eng = self.engine
            w = eng.tasks[k].penalty.derivative(self.error[k])
            if eng.sigma[k] is not None:
                w = w * eng.sigma[k]
            self._w[k] = np.ascontiguousarray(w * eng.grid.cell_area)
        return self._w[k]

    def density(self, k: int) -> np.ndarray:
        """ρ_k = max(0, E_k) σ_k ΔA, the error that attracts the potential-field law."""
        if k not in self._rho:
            eng = self.engine
            r = np.maximum(self.error[k], 0.0)
            if eng.sigma[k] is not None:
                r = r * eng.sigma[k]
            self._rho[k] = np.ascontiguousarray(r * eng.grid.cell_area)
        return self._rho[k]

    def _members(self, agents: np.ndarray, slices: bool = False):
        """For each bound group: (group, rows of `agents` it covers, the matching agents).

        ``slices``: one group that is exactly ``agents`` (one DF, every agent asked: the
        common case) yields slices, so its rows are read and written without picking them."""
        agents = np.asarray(agents, dtype=np.int64)
        groups = self.engine.groups
        if slices and len(groups) == 1 and np.array_equal(groups[0].agents, agents):
            yield groups[0], slice(None), slice(None)
            return
        where = np.full(len(self.positions), -1, dtype=np.int64)
        where[agents] = np.arange(len(agents))
        for grp in groups:
            rows = where[grp.agents]
            sel = rows >= 0
            if sel.any():
                yield grp, rows[sel], sel

    def local(self, agents: np.ndarray, radius: float = 0.0, descent: bool = True) -> Local:
        """−∂J/∂p, −∂J/∂θ, ∫D_i and C_i^R (R = ``radius``; 0 skips C) for the agents.

        ``descent=False``: only ∫D_i and C_i^R are asked for; −∂J/∂p may then be left out
        (zeros) where that saves work (Gaussian DFs). The others are the same bits either way.
        """
        agents = np.asarray(agents, dtype=np.int64)
        n = len(agents)
        acc = np.zeros((n, 5))
        eng = self.engine
        area = eng.grid.cell_area
        for grp, rows, sel in self._members(agents, slices=True):
            ids = grp.agents[sel]
            w = self.descent_weight(grp.task)
            e = self.error[grp.task]
            if eng.backend == "reference":
                out = _local_dense(
                    eng, grp.footprint, self.positions[ids], self.headings[ids], w, e, radius
                )
            elif grp.rows is not None:
                out = np.zeros((len(ids), 5))
                g = eng.grid
                use_threads(eng.threads, len(ids) * window_cells(max(grp.prm[3], radius), g))
                disk_rows.local_disks(
                    np.ascontiguousarray(grp.rows[sel]), np.ascontiguousarray(self.positions[ids]),
                    g.origin[0], g.origin[1], g.dx, g.dy, w, e, float(radius), out,
                )  # fmt: skip
            elif grp.code == NO_KERNEL:
                out = window.local(grp.footprint, eng.grid, eng.mesh(), self.positions[ids],
                                   self.headings[ids], w, e, float(radius))  # fmt: skip
            else:
                out = np.zeros((len(ids), 5))
                if not descent and grp.code == GAUSSIAN:
                    w = np.zeros((0, 0))  # the kernel skips its dot products with W
                g = eng.grid
                use_threads(eng.threads, len(ids) * window_cells(max(grp.prm[3], radius), g))
                kernels.local(
                    grp.code, grp.prm, grp.ras,
                    np.ascontiguousarray(self.positions[ids]),
                    np.ascontiguousarray(self.headings[ids]),
                    g.origin[0], g.origin[1], g.dx, g.dy, w, e, float(radius), out,
                )  # fmt: skip
            _accumulate(acc, rows, grp.weights[sel, None] * out)
        return Local(acc[:, 0:2], acc[:, 2], acc[:, 3] * area, acc[:, 4] * area)

    def potential(self, agents: np.ndarray, gamma_pf: float, gamma_d: float) -> np.ndarray:
        """Σ_k ω_ik ∫ K(q − p_i) max(0, E_k) σ_k dq (Eq. 15 with β = 1) for the agents."""
        agents = np.asarray(agents, dtype=np.int64)
        acc = np.zeros((len(agents), 2))
        by_task: dict[int, list[tuple[np.ndarray | slice, np.ndarray]]] = {}
        for grp, rows, sel in self._members(agents, slices=True):
            by_task.setdefault(grp.task, []).append((rows, grp.weights[sel]))
        for k, parts in by_task.items():
            if len(parts) == 1:  # one group (its rows may be a slice: every agent)
                rows, wts = parts[0]
            else:
                rows = np.concatenate([r for r, _ in parts])
                wts = np.concatenate([w for _, w in parts])
            # an agent may carry several DFs for one task: evaluate each agent once (rows that
            # already ascend, one DF per agent, are their own unique rows: skip the sort)
            uniq: np.ndarray | slice
            inv: np.ndarray | slice
            if isinstance(rows, slice) or len(rows) < 2 or bool(np.all(rows[1:] > rows[:-1])):
                uniq, inv = rows, slice(None)
            else:
                uniq, inv = np.unique(rows, return_inverse=True)
            u = self.engine.potential(self.density(k), self.positions[agents[uniq]], gamma_pf,
                                      gamma_d, *self._pf_inputs(k))  # fmt: skip
            _accumulate(acc, rows, wts[:, None] * u[inv], distinct=isinstance(inv, slice))
        return acc

    def _pf_inputs(self, k: int) -> tuple:
        """What the error pass of task k knows for :meth:`Engine.potential`: its need cells,
        its count of cells with ρ > 0, the tiles it changed, its counts per tile."""
        return (
            self.need[k] if self.need else None,
            self.positive[k] if self.positive else None,
            self.changed[k] if self.changed else None,
            self.positive_tiles[k] if self.positive_tiles else None,
        )


def _accumulate(acc: np.ndarray, rows, values: np.ndarray, distinct: bool = False) -> None:
    """acc[rows] += values, as ``np.add.at`` adds them (0 + x, so −0 becomes +0, as there).
    ``rows`` a slice, or ``distinct`` (no row repeats): one addition does what ``np.add.at``
    does, without its slow loop."""
    if isinstance(rows, slice):
        np.add(acc, values, out=acc)
    elif distinct:
        acc[rows] += values
    else:
        np.add.at(acc, rows, values)


def window_cells(reach: float, g: Grid) -> float:
    """Cells of one agent's square window of half-width ``reach``."""
    return (2.0 * reach / g.dx + 1.0) * (2.0 * reach / g.dy + 1.0)


def _weighted_sum(values: np.ndarray, sigma: np.ndarray | None) -> float:
    return float(np.sum(values if sigma is None else values * sigma))


def _local_dense(eng: Engine, fp: Footprint, pos, th, W, E, radius) -> np.ndarray:
    """Reference for :func:`kernels.local`: every cell of the grid, plain NumPy."""
    X, Y = eng.mesh()
    out = np.zeros((len(pos), 5))
    for a, (p, h) in enumerate(zip(pos, th, strict=True)):
        ox, oy = X - p[0], Y - p[1]
        v, dx, dy, dt = fp.evaluate(ox, oy, h)
        out[a, 0] = np.sum(dx * W)
        out[a, 1] = np.sum(dy * W)
        out[a, 2] = np.sum(dt * W)
        out[a, 3] = np.sum(v)
        if radius > 0:
            out[a, 4] = np.sum(np.where(ox * ox + oy * oy <= radius * radius, E + v, 0.0))
    return out
