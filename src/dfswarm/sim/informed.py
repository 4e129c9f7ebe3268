"""The laws' view when each agent acts on its own estimate Ê_i (decentralised execution).

Agent i acts on Ê_i = D* − D_i − Σ_j D_j(p̂_j) over the agents it knows (its table).
:class:`InformedFields` answers the laws' questions (``local``, ``potential``) on Ê_i from the
shared fields plus per-agent corrections (:mod:`dfswarm.core.estimate`): DF *splats* over the
agents i knows wrongly or not at all, on the base (E or D*) that needs fewer of them.

With ``[communication] accuracy`` > 0 the potential field's corrections are computed on a
coarser grid away from the agent (:mod:`dfswarm.core.coarse`): the shared part of every
answer and the local integrals stay exact; the corrections' error stays under the accuracy
asked (measured, not proven).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .communication import Tables, fit_tables

NEAR_BLOCKS = 2  # coarse corrections: the potential field's kernel is exact this many coarse
# cells around the agent (it is steep there: ≈ 1/d² at the default γ_D)

if TYPE_CHECKING:
    from ..core.binding import Local
    from ..core.engine import FieldState
    from ..core.fields import Fields
    from .state import SimState


class InformedFields:
    """The laws' view of one instant when each agent acts on its own estimate Ê_i.

    It implements :class:`dfswarm.core.fields.Fields` as :class:`dfswarm.core.engine.FieldState`
    does (``local``, ``potential``) for the agents asked, each on its own Ê_i; an agent whose
    estimate equals E where the answer depends on it gets exactly the shared answer. There is
    no shared error field (``error`` is None): each agent has its own.
    """

    error = None  # no agent knows E: a law that reads it declares requires_global()
    descent_optional = False  # local(descent=False) computes the same as local()

    def __init__(
        self, fs: FieldState, tables: Tables, state: SimState, accuracy: float = 0.0
    ) -> None:
        from ..core.coarse import coarsening
        from ..core.estimate import footprint_tables
        from ..core.estimate_lists import known_exact
        from ..core.jit import use_threads

        self.fs = fs
        self.engine = fs.engine
        self.desired = fs.desired  # D* is mission knowledge: every agent knows it exactly
        self.positions = fs.positions
        self.headings = fs.headings
        self.time = fs.time
        self.tables = fit_tables(tables, len(fs.positions))
        eng = fs.engine
        self._h = min(eng.grid.dx, eng.grid.dy)
        if any(grp.rows is not None for grp in eng.groups):  # one footprint per group here
            raise ValueError("decentralised knowledge: agents whose DFs are bound as rows "
                             "(altitude missions) need global knowledge")  # fmt: skip
        fps = [grp.footprint for grp in eng.groups]
        tables_: Any = footprint_tables(fps, self._h) if fps else None
        self._fp_tables = tables_
        # the corrections' coarsening factor (1: exact)
        self.coarsening = coarsening(accuracy, tables_[0], tables_[1], self._h) if fps else 1
        self._cache: dict[tuple, Any] = {}
        n = len(fs.positions)
        t = self.tables
        now = (np.ascontiguousarray(fs.positions, dtype=float),
               np.ascontiguousarray(fs.headings, dtype=float))  # fmt: skip
        use_threads(eng.threads, float(len(t.stamp)) ** 2)
        self.known, self.exact = known_exact(t.stamp, t.pos, t.head, *now)
        self._n = n

    # -------------------------------------------------------------- splat lists
    def _slots(self, k: int):
        """Task k's bound DFs: (agent, footprint-table index, support) per slot."""
        key = ("slots", k)
        if key not in self._cache:
            ag, fi, sp = [], [], []
            for f, grp in enumerate(self.engine.groups):
                if grp.task == k:
                    ag.append(grp.agents)
                    fi.append(np.full(len(grp.agents), f))
                    sp.append(np.full(len(grp.agents), grp.prm[3]))
            cat = (
                (lambda x, t: np.concatenate(x).astype(t)) if ag else (lambda x, t: np.zeros(0, t))
            )
            self._cache[key] = (cat(ag, np.int64), cat(fi, np.int64), cat(sp, float))
        return self._cache[key]

    def _sat(self, k: int) -> np.ndarray:
        """The summed-area table of D*_k > 0, (nx + 1, ny + 1)."""
        key = ("sat", k)
        if key not in self._cache:
            m = (self.fs.desired[k] > 0).astype(np.int64)
            sat = np.zeros((m.shape[0] + 1, m.shape[1] + 1), dtype=np.int64)
            sat[1:, 1:] = m.cumsum(0).cumsum(1)
            self._cache[key] = sat
        return self._cache[key]

    def _touches_need(self, k: int, xy: np.ndarray, supp: np.ndarray) -> np.ndarray:
        """Whether the square around each point (half side = support) holds a cell D*_k > 0."""
        g = self.engine.grid
        sat = self._sat(k)
        nx, ny = g.shape
        x0, y0 = g.origin
        i0 = np.clip(np.ceil((xy[:, 0] - supp - x0) / g.dx), 0, nx).astype(np.int64)
        i1 = np.clip(np.floor((xy[:, 0] + supp - x0) / g.dx) + 1, 0, nx).astype(np.int64)
        j0 = np.clip(np.ceil((xy[:, 1] - supp - y0) / g.dy), 0, ny).astype(np.int64)
        j1 = np.clip(np.floor((xy[:, 1] + supp - y0) / g.dy) + 1, 0, ny).astype(np.int64)
        i1, j1 = np.maximum(i1, i0), np.maximum(j1, j0)
        return (sat[i1, j1] - sat[i0, j1] - sat[i1, j0] + sat[i0, j0]) > 0

    def splats(self, k: int, agents: np.ndarray, reach: np.ndarray | None):
        """Per agent of ``agents``: its base (0: E, 1: D*) and its splats, as a CSR list
        (ptr, rows of (footprint, x, y, θ, sign)), keeping only the splats that matter: those
        within ``reach`` (+ their support) of the agent, or with ``reach`` None those that
        touch a cell where D*_k > 0. The base with fewer such splats is taken
        (:func:`dfswarm.core.estimate_lists.splat_lists`)."""
        from ..core.estimate_lists import splat_lists

        sa, sf, ss = self._slots(k)
        g = self.engine.grid
        r = np.zeros(0) if reach is None else np.ascontiguousarray(reach, dtype=float)
        t = self.tables
        key = ("need", k)  # the D* test at each slot's true pose, once
        if key not in self._cache:
            self._cache[key] = self._touches_need(k, self.positions[sa], ss)
        return splat_lists(np.ascontiguousarray(agents, dtype=np.int64), sa, sf, ss,
                           self.known, self.exact, t.pos, t.head, self.positions,
                           self.headings, r, self._cache[key], self._sat(k), g.origin[0],
                           g.origin[1], g.dx, g.dy)  # fmt: skip

    # -------------------------------------------------------------- the coarse grid
    def _frame(self, coarse: bool) -> tuple[float, float, float, float, float]:
        """(x0, y0, dx, dy, cell area) of the grid the corrections are computed on."""
        from ..core.coarse import coarse_frame

        g = self.engine.grid
        if not coarse:
            return g.origin[0], g.origin[1], g.dx, g.dy, g.cell_area
        c = self.coarsening
        x0, y0, dx, dy = coarse_frame(g.origin[0], g.origin[1], g.dx, g.dy, c)
        return x0, y0, dx, dy, c * c * g.cell_area

    def _coarse(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task k's (E, D*, σ) as block means on the coarse grid (σ empty: σ = 1)."""
        from ..core.coarse import block_mean

        key = ("coarse", k)
        if key not in self._cache:
            fs, c = self.fs, self.coarsening
            sig = self.engine.sigma[k]
            self._cache[key] = (block_mean(fs.error[k], c), block_mean(fs.desired[k], c),
                                _sigma(None if sig is None else block_mean(sig, c)))  # fmt: skip
        return self._cache[key]

    # -------------------------------------------------------------- the laws' questions
    def local(self, agents: np.ndarray, radius: float = 0.0, descent: bool = True) -> Local:
        """As :meth:`FieldState.local`, each agent on its own Ê_i (``descent`` is ignored:
        the corrected kernels compute −∂J/∂p anyway)."""
        from ..core import kernels
        from ..core.binding import Local
        from ..core.estimate import local_corrected
        from ..core.jit import use_threads

        fs, eng = self.fs, self.engine
        agents = np.asarray(agents, dtype=np.int64)
        acc = np.zeros((len(agents), 5))
        g = eng.grid
        area = g.cell_area
        for grp, rows, sel in fs._members(agents):
            ids = grp.agents[sel]
            k = grp.task
            w, e = fs.descent_weight(k), fs.error[k]
            out = np.zeros((len(ids), 5))
            args = (g.origin[0], g.origin[1], g.dx, g.dy)
            kernels.local(grp.code, grp.prm, grp.ras,
                          np.ascontiguousarray(fs.positions[ids]),
                          np.ascontiguousarray(fs.headings[ids]), *args, w, e, float(radius),
                          out)  # fmt: skip
            reach = np.full(len(ids), max(grp.prm[3], float(radius)))
            base, ptr, sp = self.splats(k, ids, reach)
            sig = _sigma(eng.sigma[k])
            for b, base_field in ((0, e), (1, fs.desired[k])):
                pick = np.flatnonzero((base == b) & (np.diff(ptr) > 0))
                if pick.size == 0:
                    continue
                pp, ss = _subset(ptr, sp, pick)
                o = np.zeros((pick.size, 5))
                use_threads(eng.threads, self._work(ss))
                local_corrected(grp.code, grp.prm, grp.ras,
                                np.ascontiguousarray(fs.positions[ids[pick]]),
                                np.ascontiguousarray(fs.headings[ids[pick]]), pp, ss,
                                *self._fp_tables, np.ascontiguousarray(base_field), fs.desired[k],
                                sig, float(eng.tasks[k].penalty.power), area, *args,
                                float(radius), o)  # fmt: skip
                out[pick] = o
            np.add.at(acc, rows, grp.weights[sel, None] * out)
        return Local(acc[:, 0:2], acc[:, 2], acc[:, 3] * area, acc[:, 4] * area)

    def _corrections(self, k: int, uniq_agents: np.ndarray, gamma_pf: float, gamma_d: float):
        """(base, out (n, 3)) for these agents of task k: PF and L1 corrections."""
        from ..core.estimate import ALL_CELLS, pf_correction
        from ..core.jit import use_threads

        fs, eng = self.fs, self.engine
        base, ptr, sp = self.splats(k, uniq_agents, None)
        out = np.zeros((len(uniq_agents), 3))
        fine = (fs.error[k], fs.desired[k], _sigma(eng.sigma[k]), *self._frame(False))
        # exact: every cell on the mission's grid; coarse: the blocks near the agent (where
        # the kernel is steep) on the mission's grid, the others on the coarse grid
        passes = [(fine, ALL_CELLS, 1.0)]
        if self.coarsening > 1:
            c = self.coarsening
            cf = self._frame(True)
            coarse, frame = (*self._coarse(k), *cf), cf[:4]
            rho = NEAR_BLOCKS * max(frame[2], frame[3])
            passes = [(fine, np.array([rho * rho, 1.0, c, *frame]), 1.0),
                      (coarse, np.array([rho * rho, 0.0, 1.0, *frame]), float(c * c))]  # fmt: skip
        for b in (0, 1):
            pick = np.flatnonzero((base == b) & (np.diff(ptr) > 0))
            if pick.size == 0:
                continue
            pp, ss = _subset(ptr, sp, pick)
            use_threads(eng.threads, self._work(ss))
            for (E, D, sig, x0, y0, dx, dy, area), part, cells in passes:
                o = np.zeros((pick.size, 3))
                pf_correction(np.ascontiguousarray(self.positions[uniq_agents[pick]]), pp, ss,
                              *self._fp_tables, np.ascontiguousarray((E, D)[b]), E, D, sig,
                              area, x0, y0, dx, dy, float(gamma_pf), float(gamma_d), part,
                              o)  # fmt: skip
                o[:, 2] *= cells  # the L1 change: a sum of cells (a coarse one is c² of them)
                out[pick] += o
        return base, out

    def _work(self, rows: np.ndarray) -> float:
        """Cell visits of these splats (one footprint's window each): whether to use threads."""
        prms = self._fp_tables[1]
        return float(((2.0 * prms[rows[:, 0].astype(np.int64), 3] / self._h) ** 2).sum())

    def _dstar_density(self, k: int) -> np.ndarray:
        key = ("rho*", k)
        if key not in self._cache:
            eng = self.engine
            r = np.maximum(self.fs.desired[k], 0.0)
            if eng.sigma[k] is not None:
                r = r * eng.sigma[k]
            self._cache[key] = np.ascontiguousarray(r * eng.grid.cell_area)
        return self._cache[key]

    def potential(self, agents: np.ndarray, gamma_pf: float, gamma_d: float) -> np.ndarray:
        """As :meth:`FieldState.potential`, each agent on its own Ê_i."""
        fs, eng = self.fs, self.engine
        agents = np.asarray(agents, dtype=np.int64)
        acc = np.zeros((len(agents), 2))
        by_task: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for grp, rows, sel in fs._members(agents):
            by_task.setdefault(grp.task, []).append((rows, grp.weights[sel]))
        for k, parts in by_task.items():
            rows = np.concatenate([r for r, _ in parts])
            wts = np.concatenate([w for _, w in parts])
            uniq, inv = np.unique(rows, return_inverse=True)
            ua = agents[uniq]
            cells = fs.need[k] if fs.need else None
            base, corr = self._corrections(k, ua, gamma_pf, gamma_d)
            u = eng.potential(fs.density(k), self.positions[ua], gamma_pf, gamma_d, cells)
            onD = np.flatnonzero(base == 1)
            if onD.size:
                method = eng.last_pf_method
                u[onD] = eng.potential(self._dstar_density(k), self.positions[ua[onD]],
                                       gamma_pf, gamma_d, cells)  # fmt: skip
                eng.last_pf_method = method
            u += corr[:, :2]
            np.add.at(acc, rows, wts[:, None] * u[inv])
        return acc

    # -------------------------------------------------------------- what it costs
    def estimate_error(self) -> np.ndarray:
        """Per agent: Σ_k ‖max(0, Ê_ik) − max(0, E_k)‖₁ / Σ_k ‖max(0, E_k)‖₁ over the tasks
        it serves (NaN for agents that serve none; 0 where E ≤ 0 everywhere and Ê_i too)."""
        fs = self.fs
        n = self._n
        num = np.zeros(n)
        den = np.zeros(n)
        serves = np.zeros(n, dtype=bool)
        for k in range(len(self.engine.tasks)):
            sa, _, _ = self._slots(k)
            ag = np.unique(sa)
            if ag.size == 0:
                continue
            serves[ag] = True
            ep = np.maximum(fs.error[k], 0.0)
            tot = float(ep.sum())
            base, corr = self._corrections(k, ag, 1.0, 1.0)
            off_d = float(np.abs(np.maximum(fs.desired[k], 0.0) - ep).sum())
            num[ag] += np.where(base == 1, off_d, 0.0) + corr[:, 2]
            den[ag] += tot
        with np.errstate(invalid="ignore", divide="ignore"):
            err = np.where(den > 0, np.maximum(num, 0.0) / np.where(den > 0, den, 1.0), 0.0)
        return np.where(serves, err, np.nan)


def _sigma(sigma) -> np.ndarray:
    """σ for the kernels: an empty array means σ = 1."""
    return np.empty((0, 0)) if sigma is None else np.ascontiguousarray(sigma, dtype=float)


def _subset(ptr: np.ndarray, rows: np.ndarray, pick: np.ndarray):
    """The CSR list (ptr, rows) restricted to the entries ``pick``."""
    lens = np.diff(ptr)[pick]
    pp = np.zeros(pick.size + 1, dtype=np.int64)
    np.cumsum(lens, out=pp[1:])
    take = np.repeat(ptr[pick] - pp[:-1], lens) + np.arange(pp[-1])
    return pp, np.ascontiguousarray(rows[take])


if TYPE_CHECKING:  # mypy checks that both views implement the laws' protocol

    def _implements(informed: InformedFields, shared: FieldState) -> tuple[Fields, Fields]:
        return informed, shared
