"""The numerical core: from agent poses to fields, costs and per-agent integrals.

One step of the data flow (DESIGN.md): splat every agent's DF onto the grid (Eq. 4), form the
error E = D* − D (Eq. 6) and the cost J (Eq. 7) of every task, then answer the laws' questions
for any set of agents: −∂J/∂p_i (Eq. 8), C_i^R and ∫D_i (Eq. 16), the potential-field
integral (Eq. 15). Two backends give the same answers:

* ``"fast"`` — compiled kernels that touch only each agent's support, and the potential-field
  integral by direct sum over the cells where E > 0 or by FFT, whichever is cheaper;
* ``"reference"`` — every agent over every cell, written plainly in NumPy (for tests and as
  the benchmark's dense baseline).

A footprint without a compiled kernel (:func:`dfswarm.core.footprints.kernel_code`) is
evaluated on the fast backend by its own ``evaluate`` over each agent's window
(:mod:`dfswarm.core.window`), its group only: the others keep their kernels.

Everything here is pure: arrays in, arrays out.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from . import disk_rows, incremental, pf_kernels, splat, window
from .binding import Slot
from .disk_rows import ROW
from .field_state import FieldState, window_cells
from .fieldpass import PassBuffers, error_fields, new_buffers, tiles_of
from .footprints import DISK, GAUSSIAN, NO_KERNEL, Footprint, kernel_code
from .grid import Grid
from .jit import resolve_threads, use_threads
from .pfkernel import pf_weight_masked
from .potential_fft import PotentialFFT, best_coarsening, direct_is_cheaper
from .tasks import Task

BACKENDS = ("fast", "reference")
FFT_THREADED_POINTS = 1 << 20
PF_METHODS = ("auto", "direct", "fft")


class _Group(NamedTuple):
    task: int
    footprint: Footprint
    prm: np.ndarray
    ras: np.ndarray
    agents: np.ndarray
    weights: np.ndarray
    code: int  # the compiled kernel's code (footprints.GAUSSIAN, ...) or NO_KERNEL
    # a row group (disks, one parameter row per agent; :mod:`.disk_rows`): (n, 4), else None;
    # its ``footprint`` is then its first agent's and ``prm`` the row of largest support
    rows: np.ndarray | None = None


class Engine:
    """Fields and per-agent integrals for a fixed grid and set of tasks."""

    def __init__(
        self,
        grid: Grid,
        tasks: Sequence[Task],
        *,
        backend: str = "fast",
        pf_method: str = "auto",
        reuse_buffers: bool = False,
        threads: int | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r} (choose one of {BACKENDS})")
        if pf_method not in PF_METHODS:
            raise ValueError(f"unknown pf_method {pf_method!r} (choose one of {PF_METHODS})")
        self.grid = grid
        self.tasks = tuple(tasks)
        self.backend = backend
        # threads of the compiled kernels and FFTs (None: every core); results do not depend on it
        self.threads = resolve_threads(threads)
        self.pf_method = pf_method
        self.sigma = [task.weighting(grid) for task in self.tasks]
        self._regions: dict[int, tuple[object, np.ndarray]] = {}
        self._static: dict[int, np.ndarray] = {}
        self._need: dict[int, np.ndarray] = {}
        self._fft: dict[tuple[float, float, int], PotentialFFT] = {}
        self._mesh: tuple[np.ndarray, np.ndarray] | None = None
        self.groups: list[_Group] = []
        self.slots: tuple[Slot, ...] = ()
        self.last_pf_method = ""
        # with reuse_buffers, each evaluate() overwrites the arrays of the previous FieldState,
        # and recomputes only the tiles where D changed since then (:mod:`.incremental`)
        self.reuse_buffers = reuse_buffers
        self.incremental = reuse_buffers and backend == "fast"
        self.tiles = tiles_of(grid.shape)
        self._buffers: dict[int, tuple[np.ndarray, PassBuffers]] = {}
        self._last_need: dict[int, np.ndarray] = {}
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # poses the buffers hold
        self._reach: np.ndarray | None = None
        # (tiles can follow the binding: static tasks, Gaussian DFs; agent·cells of a splat)
        self._incremental_binding: tuple[bool, float] | None = None
        self.last_dirty: float = 1.0  # share of the tiles the last evaluate() recomputed
        self.stamp = 0  # evaluations so far (what a reused ρ is "as of", for the FFT's spreading)

    def set_tasks(self, tasks: Sequence[Task]) -> None:
        """Replace the tasks (a target moved, a region added, …): every cache that depends on
        them is dropped; the grid's caches (mesh, FFT plans) are kept."""
        if len(tasks) != len(self.tasks):
            raise ValueError("set_tasks keeps the number of tasks")
        self.tasks = tuple(tasks)
        self.sigma = [task.weighting(self.grid) for task in self.tasks]
        live = {id(r) for task in self.tasks for r in task.regions}
        self._regions = {key: v for key, v in self._regions.items() if key in live}
        self._static.clear()
        self._need.clear()
        self._last_need.clear()
        self._last = None
        self._incremental_binding = None
        for _, buf in self._buffers.values():  # W and ρ must be zero off the (new) need cells
            buf.W.fill(0.0)
            buf.rho.fill(0.0)

    # ----------------------------------------------------------------- binding
    def bind(self, slots: Sequence[Slot], per_agent: bool = False) -> None:
        """Set which agent serves which task with which DF (call again after any change).

        ``per_agent``: the slots' DFs differ from agent to agent (altitude missions): the disks
        among them are bound as one row group per task (:mod:`.disk_rows`), one kernel call for
        all of them instead of one per agent, with the same values."""
        self.slots = tuple(slots)
        self._last = None
        self._reach = None  # per agent: its DFs' largest support radius (from the binding)
        self._incremental_binding = None
        h = min(self.grid.dx, self.grid.dy)
        by_key: dict[tuple[int, int], list[Slot]] = {}
        fps: dict[int, Footprint] = {}
        disks: dict[int, list[tuple[Slot, Footprint]]] = {}
        codes: dict[type, int] = {}  # kernel_code depends on the class only
        for s in self.slots:
            if per_agent and self.backend == "fast":
                fp = s.footprint.resolve(h)
                cls = type(fp)
                if cls not in codes:
                    codes[cls] = kernel_code(fp)
                if codes[cls] == DISK:
                    disks.setdefault(s.task, []).append((s, fp))
                    continue
            by_key.setdefault((s.task, id(s.footprint)), []).append(s)
            fps[id(s.footprint)] = s.footprint
        self.groups = [self._row_group(k, members, h) for k, members in disks.items()]
        for (k, fid), members in by_key.items():
            fp = fps[fid].resolve(h)
            self.groups.append(
                _Group(
                    k,
                    fp,
                    np.ascontiguousarray(fp.params(h), dtype=float),
                    np.ascontiguousarray(fp.raster_values(), dtype=float),
                    np.array([s.agent for s in members], dtype=np.int64),
                    np.array([s.weight for s in members], dtype=float),
                    kernel_code(fp),
                )
            )

    @staticmethod
    def _row_group(k: int, members: list[tuple[Slot, Footprint]], h: float) -> _Group:
        rows = np.array([fp.params(h) for _, fp in members], dtype=float).reshape(-1, ROW)
        widest = int(np.argmax(rows[:, 3]))
        return _Group(k, members[0][1], rows[widest].copy(), np.zeros((1, 1)),
                      np.array([s.agent for s, _ in members], dtype=np.int64),
                      np.array([s.weight for s, _ in members], dtype=float), DISK,
                      np.ascontiguousarray(rows))  # fmt: skip

    # ----------------------------------------------------------------- fields
    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The cell centres' coordinates ``(X, Y)`` (each (nx, ny)), computed once."""
        if self._mesh is None:
            self._mesh = self.grid.mesh()
        return self._mesh

    def splat(self, footprint: Footprint, positions, headings=None, out=None) -> np.ndarray:
        """Σ of ``footprint`` placed at each of ``positions`` (n, 2), on the grid."""
        g = self.grid
        out = np.zeros(g.shape) if out is None else out
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        th = np.zeros(len(pos)) if headings is None else np.asarray(headings, float)
        if len(pos) == 0:
            return out
        h = min(g.dx, g.dy)
        fp = footprint.resolve(h)
        prm = np.ascontiguousarray(fp.params(h), dtype=float)
        ras = np.ascontiguousarray(fp.raster_values(), dtype=float)
        return self._splat(fp, kernel_code(fp), prm, ras, pos, np.ascontiguousarray(th), out)

    def _splat(self, fp: Footprint, code: int, prm, ras, pos, th, out) -> np.ndarray:
        """out += Σ_i D_i for a resolved footprint, its kernel's code and parameters."""
        if self.backend == "reference":
            X, Y = self.mesh()
            for p, a in zip(pos, th, strict=True):
                out += fp.evaluate(X - p[0], Y - p[1], a)[0]
            return out
        if code == NO_KERNEL:
            return window.splat(fp, self.grid, self.mesh(), pos, th, out)
        g = self.grid
        use_threads(self.threads, len(pos) * window_cells(prm[3], g))
        splat.splat(code, prm, ras, pos, th, *g.origin, g.dx, g.dy, out)
        return out

    def desired(self, k: int, t: float) -> np.ndarray:
        """D*_k(q, t): every active target and region term of task k (Eq. 5, 17)."""
        task = self.tasks[k]
        if task.is_static and k in self._static:
            return self._static[k]
        out = np.zeros(self.grid.shape)
        for region in task.regions:
            if region.schedule.active(t):
                key = id(region)  # the region is kept beside its values: ids may be reused
                if key not in self._regions or self._regions[key][0] is not region:
                    self._regions[key] = (region, region.values(self.grid))
                out += self._regions[key][1]
        for tg in task.targets:
            if tg.schedule.active(t):
                self.splat(tg.footprint, tg.position_at(t)[None, :], [tg.heading], out=out)
        if task.is_static:
            self._static[k] = out
        return out

    def need_cells(self, k: int, dstar: np.ndarray) -> np.ndarray:
        """Flat indices of the cells where D*_k > 0 (cached while D*_k is static)."""
        if self.tasks[k].is_static:
            if k not in self._need:
                self._need[k] = np.flatnonzero(dstar > 0.0)
            return self._need[k]
        return np.flatnonzero(dstar > 0.0)

    def evaluate(self, positions: np.ndarray, headings: np.ndarray, t: float = 0.0) -> FieldState:
        """Fields and costs of every task with the bound agents at the given poses."""
        pos = np.ascontiguousarray(np.asarray(positions, float).reshape(-1, 2))
        th = np.ascontiguousarray(np.asarray(headings, float).reshape(-1))
        mask = self._changed_tiles(pos, th)
        dirty = 1.0 if mask is None else float(np.count_nonzero(mask)) / mask.size
        self._last = None  # until this evaluation has filled the buffers
        self.stamp += 1
        current = [self._buffer(k)[0] for k in range(len(self.tasks))]
        g, ts = self.grid, self.tiles.size
        for c in current:
            c.fill(0.0) if mask is None else incremental.zero_tiles(c, mask, ts)
        for grp in self.groups:
            a = grp.agents
            if grp.rows is not None:  # never incremental: the tiles are for Gaussians only
                use_threads(self.threads, len(a) * window_cells(grp.prm[3], g))
                disk_rows.splat_disks(grp.rows, np.ascontiguousarray(pos[a]), *g.origin, g.dx,
                                      g.dy, current[grp.task])  # fmt: skip
            elif mask is None:
                self._splat(grp.footprint, grp.code, grp.prm, grp.ras, pos[a], th[a],
                            current[grp.task])  # fmt: skip
            else:
                use_threads(self.threads, len(a) * window_cells(grp.prm[3], g) * dirty)
                splat.splat_tiles(grp.prm, np.ascontiguousarray(pos[a]), *g.origin, g.dx, g.dy,
                                  current[grp.task], mask, ts)  # fmt: skip
        self.last_dirty = dirty
        fs = FieldState(self, pos, th, t, current, mask)
        if self.incremental:
            self._last = (pos.copy(), th.copy())
        return fs

    def _changed_tiles(self, pos: np.ndarray, th: np.ndarray) -> np.ndarray | None:
        """The tiles to recompute since the last evaluation, or None: all of them."""
        last = self._last
        if last is None or last[0].shape != pos.shape:
            return None
        if self._incremental_binding is None:  # once per binding: is it one tiles can follow?
            ok = all(t.is_static for t in self.tasks) and all(
                grp.code == GAUSSIAN for grp in self.groups
            )
            cells = sum(len(grp.agents) * window_cells(grp.prm[3], self.grid)
                        for grp in self.groups)  # fmt: skip
            self._incremental_binding = (ok, cells)
        ok, cells = self._incremental_binding
        if not ok:
            return None
        if self._reach is None or len(self._reach) != len(pos):
            self._reach = np.zeros(len(pos))
            for grp in self.groups:
                r = self._reach[grp.agents]
                self._reach[grp.agents] = np.maximum(r, float(grp.prm[3]))
        return incremental.dirty_tiles(self.grid, self.tiles, self._reach, last, (pos, th), cells)

    def _buffer(self, k: int) -> tuple[np.ndarray, PassBuffers | None]:
        """(D, the pass's buffers) for task k: reused with ``reuse_buffers``, else fresh."""
        if not self.reuse_buffers:
            return np.zeros(self.grid.shape), None
        if k not in self._buffers:
            shape = self.grid.shape
            self._buffers[k] = (np.zeros(shape), new_buffers(shape, self.tiles))
        return self._buffers[k]

    def error_fields(
        self, k: int, dstar: np.ndarray, current: np.ndarray, need: np.ndarray, todo=None
    ) -> tuple[PassBuffers, float, int, np.ndarray | None]:
        """(E, W, ρ and the tiles' shares, J, cells with ρ > 0, the tiles recomputed) of task
        k; ``need``: its need cells, ``todo``: the only tiles to recompute (None: all)."""
        task = self.tasks[k]
        power, area = task.penalty.power, self.grid.cell_area
        _, buf = self._buffer(k)
        if buf is None:
            return (*error_fields(dstar, current, self.sigma[k], power, area, self.tiles), None)
        last = self._last_need.get(k)
        stale = None if last is None or last is need else last
        self._last_need[k] = need
        if stale is not None:
            todo = None
        out = error_fields(dstar, current, self.sigma[k], power, area, self.tiles, buf, stale,
                           todo)  # fmt: skip
        return (*out, todo)

    # ----------------------------------------------------------------- potential field
    def _fft_for(self, gamma_pf: float, gamma_d: float, n_agents: int) -> PotentialFFT:
        key = (float(gamma_pf), float(gamma_d), best_coarsening(self.grid, n_agents))
        if key not in self._fft:
            self._fft[key] = PotentialFFT(self.grid, *key)
        fft = self._fft[key]
        # threaded FFTs pay off from about 2^20 points only (measured: two workers on a 540²
        # transform took 1.1×, on 270² 3× the time of one; on 1080² 0.7×)
        fft.workers = self.threads if fft.shape[0] * fft.shape[1] >= FFT_THREADED_POINTS else 1
        fft.threads = self.threads
        return fft

    def potential(
        self,
        rho: np.ndarray,
        pos: np.ndarray,
        gamma_pf: float,
        gamma_d: float,
        cells: np.ndarray | None = None,
        n_positive: int | None = None,
        changed=None,
        positive: tuple[np.ndarray, int] | None = None,
    ):
        """Σ_q K(q − p) ρ_q for each point (Eq. 15 without β), ρ = max(0, E)·σ·ΔA.

        ``cells``: flat indices of the only cells where ρ may be > 0 (e.g. the need cells of
        the task); None scans the whole grid. ``n_positive``: the number of cells with ρ > 0,
        if known (then the cells are listed only for the direct sum). ``changed``: where ρ, a
        buffer of this engine, changed since the previous evaluation (see
        :meth:`PotentialFFT.node_masses`). ``positive`` = (cells with ρ > 0 per tile, as
        (tiles along x, along y), tile size), as the error pass counts them: the near sums
        skip the rows of tiles with none (the same bits).
        """
        n = len(pos)
        out = np.zeros((n, 2))
        if n == 0:
            return out
        if self.backend == "reference":
            X, Y = self.mesh()
            for a, p in enumerate(pos):
                ox, oy = X - p[0], Y - p[1]
                k = pf_weight_masked(rho, ox * ox + oy * oy, gamma_pf, gamma_d)
                out[a] = (np.sum(k * ox), np.sum(k * oy))
            self.last_pf_method = "dense"
            return out
        method = self.pf_method
        flat = rho.ravel()
        if n_positive is None:
            n_positive = int(np.count_nonzero(flat > 0.0 if cells is None else flat[cells] > 0.0))
        if method == "auto":
            method = "direct" if direct_is_cheaper(self.grid, n, n_positive) else "fft"
        self.last_pf_method = method
        if n_positive == 0:
            return out
        if method == "direct":
            X, Y = self.mesh()
            every = np.arange(flat.size) if cells is None else cells
            qx, qy, q = pf_kernels.gather_positive(every, flat, X.ravel(), Y.ravel(),
                                                   n_positive)  # fmt: skip
            use_threads(self.threads, n * q.size)
            pf_kernels.pf_direct(np.ascontiguousarray(pos), qx, qy, q, float(gamma_pf),
                                 float(gamma_d), out)  # fmt: skip
            return out
        return self._fft_for(gamma_pf, gamma_d, n)(rho, pos, changed, positive)


__all__ = ["BACKENDS", "PF_METHODS", "Engine", "FieldState", "Slot"]
