"""What each agent knows: global knowledge, or a communication graph with range, loss and delay.

Every agent knows the mission (D*, the targets' schedules, who is in the swarm and with which
DFs) and its own pose exactly. With ``knowledge = "neighbors"`` or ``"gossip"`` it learns the
others' poses only from messages over a disk graph (i hears j when |p_i − p_j| ≤ range):

* ``neighbors`` — one hop: every ``period`` steps each agent broadcasts its own pose and time
  stamp; a receiver keeps the latest entry it heard from each sender;
* ``gossip`` — every agent relays its whole table of (agent, pose, stamp), merged by the
  freshest stamp: a max-consensus on the swarm's state, one hop per round, multi-hop.

Each link drops a message with probability ``loss`` (one seeded generator, carried in the
state); a message sent at step k is merged into the receiver's table at step k + ``delay``;
an entry older than ``max_age`` seconds is forgotten. The tables are carried, read-only, in
``SimState.extra["communication"]`` (a new :class:`Tables` every round: copy on write).

Agent i then acts on Ê_i = D* − D_i − Σ_j D_j(p̂_j) over the agents it knows, for every law and
task: :class:`InformedFields` answers the laws' questions (``local``, ``potential``) on Ê_i,
computed from the shared fields plus exact per-agent corrections
(:mod:`dfswarm.core.estimate`).

A round happens at reset and after every step's motion and events, on the new poses, so that
with no loss and no delay an agent knows at step k what its neighbours' poses are at step k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..core.engine import FieldState
    from .simulator import Simulator
    from .state import SimState

KNOWLEDGE = ("global", "neighbors", "gossip")
ENTRY_BYTES = 36  # one table entry on the wire: agent id (int32), x, y, θ, stamp (float64)
KEY = "communication"


@dataclass(frozen=True)
class Communication:
    """How agents learn each other's poses (see the module's text). ``range`` in length units
    (inf: everyone hears everyone), ``delay`` and ``period`` in steps, ``max_age`` in s."""

    knowledge: str = "global"
    range: float = math.inf
    loss: float = 0.0
    delay: int = 0
    period: int = 1
    max_age: float = math.inf
    seed: int = 0

    def __post_init__(self) -> None:
        if self.knowledge not in KNOWLEDGE:
            raise ValueError(
                f"communication.knowledge: must be one of {', '.join(map(repr, KNOWLEDGE))} "
                f"(got {self.knowledge!r})"
            )
        if not (self.range >= 0):
            raise ValueError(f"communication.range: must be >= 0 (got {self.range})")
        if not (0.0 <= self.loss <= 1.0):
            raise ValueError(f"communication.loss: must be in [0, 1] (got {self.loss})")
        for name in ("delay", "period", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise ValueError(f"communication.{name}: expected an integer (got {v!r})")
        if self.delay < 0 or self.period < 1 or self.seed < 0:
            raise ValueError(
                "communication: delay must be >= 0, period >= 1 and seed >= 0 "
                f"(got {self.delay}, {self.period}, {self.seed})"
            )
        if not (self.max_age >= 0):
            raise ValueError(f"communication.max_age: must be >= 0 (got {self.max_age})")

    @property
    def is_global(self) -> bool:
        return self.knowledge == "global"


@dataclass(frozen=True, eq=False)
class Tables:
    """Every agent's table (row i: what agent i knows of agent m) and the messages in flight.

    ``stamp[i, m]`` is the time of the pose i holds for m (−inf: unknown). ``queue`` holds the
    rounds still in flight, oldest first, each as the (stamp, pos, head) tables the receivers
    will merge. The counters describe the last round.
    """

    stamp: np.ndarray  # (n, n)
    pos: np.ndarray  # (n, n, 2)
    head: np.ndarray  # (n, n)
    queue: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()
    rng_state: Any = None
    sent: int = 0  # broadcasts
    bytes: int = 0
    delivered: int = 0  # links that carried a message
    dropped: int = 0
    degree: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    components: int = 0
    totals: tuple[int, ...] = (0, 0, 0, 0)  # since reset: sent, bytes, delivered, dropped

    @property
    def n(self) -> int:
        return len(self.stamp)


def _frozen(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


def empty_tables(comm: Communication, n: int) -> Tables:
    rng = np.random.default_rng(comm.seed)
    return Tables(
        stamp=np.full((n, n), -np.inf),
        pos=np.zeros((n, n, 2)),
        head=np.zeros((n, n)),
        rng_state=rng.bit_generator.state,
    )


def _fit(t: Tables, n: int) -> Tables:
    """Tables padded for agents added while running (they are unknown to everyone)."""
    m = t.n
    if m == n:
        return t

    def pad(a: np.ndarray, fill: float) -> np.ndarray:
        out = np.full((n, n, *a.shape[2:]), fill)
        out[:m, :m] = a
        return out

    q = tuple((pad(s, -np.inf), pad(p, 0.0), pad(h, 0.0)) for s, p, h in t.queue)
    return replace(t, stamp=pad(t.stamp, -np.inf), pos=pad(t.pos, 0.0), head=pad(t.head, 0.0),
                   queue=q)  # fmt: skip


def adjacency(comm: Communication, pos: np.ndarray, active: np.ndarray) -> np.ndarray:
    """A[i, j]: active agent i hears active agent j ≠ i (|p_i − p_j| ≤ range), dense (n, n)."""
    A = active[:, None] & active[None, :]
    if not math.isinf(comm.range):
        d2 = (pos[:, 0, None] - pos[None, :, 0]) ** 2 + (pos[:, 1, None] - pos[None, :, 1]) ** 2
        A &= d2 <= comm.range * comm.range
    np.fill_diagonal(A, False)
    return A


def _components(A: np.ndarray, active: np.ndarray, unlimited: bool) -> int:
    n_active = int(active.sum())
    if n_active <= 1 or unlimited:
        return min(n_active, 1)
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    idx = np.flatnonzero(active)
    return int(connected_components(csr_matrix(A[np.ix_(idx, idx)]), directed=False)[0])


def communicate(comm: Communication, state: SimState, tables: Tables) -> Tables:
    """One round at ``state``: broadcasts, losses, delivery of what is due, forgetting."""
    from ..core.estimate import merge_freshest

    n, t = state.n_agents, state.time
    tables = _fit(tables, n)
    act = state.active
    pos = np.where(np.isnan(state.positions), 0.0, state.positions)
    head = np.asarray(state.headings)
    A = adjacency(comm, pos, act)
    degree = A.sum(axis=1)
    components = _components(A, act, math.isinf(comm.range))
    broadcasting = state.step % comm.period == 0
    st, ps, hd = np.array(tables.stamp), np.array(tables.pos), np.array(tables.head)
    # this round's messages go straight into the tables (no delay) or into the queue
    if comm.delay == 0:
        inc_s, inc_p, inc_h = st, ps, hd
    else:
        inc_s, inc_p, inc_h = np.full((n, n), -np.inf), np.zeros((n, n, 2)), np.zeros((n, n))
    sent = nbytes = delivered = dropped = 0
    rng_state = tables.rng_state
    if broadcasting and act.any():
        senders = np.flatnonzero(act)
        sent = int(senders.size)
        live = A
        if comm.loss > 0:
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = rng_state
            n_links = int(degree.sum())
            live = A.copy()  # one draw per link, links in (receiver, sender) order
            live[A] = rng.random(n_links) >= comm.loss
            rng_state = rng.bit_generator.state
            dropped = n_links - int(live.sum())
        delivered = int(live.sum())
        if comm.knowledge == "neighbors":  # t is fresher than anything held
            nbytes = sent * ENTRY_BYTES
            inc_s[live] = t
            np.copyto(inc_p, pos[None, :, :], where=live[:, :, None])
            np.copyto(inc_h, head[None, :], where=live)
        else:  # gossip: each sender's table (as it was) with its own entry made current
            known = np.isfinite(tables.stamp[senders])
            known[np.arange(senders.size), senders] = True
            nbytes = int(known.sum()) * ENTRY_BYTES
            _, snd = np.nonzero(live)
            ptr = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(live.sum(axis=1), out=ptr[1:])
            merge_freshest(ptr, snd, tables.stamp, tables.pos, tables.head, t, pos, head,
                           inc_s, inc_p, inc_h)  # fmt: skip
    queue = tables.queue
    if comm.delay > 0:
        queue = (*queue, (inc_s, inc_p, inc_h))
    while len(queue) > comm.delay:  # what was sent `delay` rounds ago arrives now
        due, queue = queue[0], queue[1:]
        fresher = due[0] > st
        np.copyto(st, due[0], where=fresher)
        np.copyto(ps, due[1], where=fresher[:, :, None])
        np.copyto(hd, due[2], where=fresher)
    if math.isfinite(comm.max_age):
        st[t - st > comm.max_age + 1e-9] = -np.inf
    st[~act, :] = -np.inf  # an agent that is not active keeps no table
    _frozen(st, ps, hd, degree, *[a for q in queue for a in q])
    tot = tuple(
        a + b for a, b in zip(tables.totals, (sent, nbytes, delivered, dropped), strict=True)
    )
    return Tables(st, ps, hd, queue, rng_state, sent, nbytes, delivered, dropped, degree,
                  components, tot)  # fmt: skip


# ---------------------------------------------------------------------------- estimates
class InformedFields:
    """The laws' view of one instant when each agent acts on its own estimate Ê_i.

    It answers what :class:`dfswarm.core.engine.FieldState` answers (``local``, ``potential``)
    for the agents asked, each on its own Ê_i; an agent whose estimate equals E where the
    answer depends on it gets exactly the shared answer.
    """

    def __init__(self, fs: FieldState, tables: Tables, state: SimState) -> None:
        from ..core.estimate import footprint_tables

        self.fs = fs
        self.engine = fs.engine
        self.desired = fs.desired  # D* is mission knowledge: every agent knows it exactly
        self.positions = fs.positions
        self.headings = fs.headings
        self.time = fs.time
        self.tables = _fit(tables, len(fs.positions))
        eng = fs.engine
        self._h = min(eng.grid.dx, eng.grid.dy)
        fps = [grp.footprint for grp in eng.groups]
        self._fp_tables: Any = footprint_tables(fps, self._h) if fps else None
        self._cache: dict[tuple, Any] = {}
        n = len(fs.positions)
        st = self.tables.stamp
        known = np.isfinite(st)
        np.fill_diagonal(known, False)
        exact = known & (self.tables.pos[..., 0] == fs.positions[None, :, 0])
        exact &= self.tables.pos[..., 1] == fs.positions[None, :, 1]
        exact &= self.tables.head == fs.headings[None, :]
        self.known, self.exact = known, exact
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

    def _touches_need(self, k: int, xy: np.ndarray, supp: np.ndarray) -> np.ndarray:
        """Whether the square around each point (half side = support) holds a cell D*_k > 0."""
        key = ("sat", k)
        g = self.engine.grid
        if key not in self._cache:
            m = (self.fs.desired[k] > 0).astype(np.int64)
            sat = np.zeros((m.shape[0] + 1, m.shape[1] + 1), dtype=np.int64)
            sat[1:, 1:] = m.cumsum(0).cumsum(1)
            self._cache[key] = sat
        sat = self._cache[key]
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
        touch a cell where D*_k > 0. The base with fewer such splats is taken."""
        sa, sf, ss = self._slots(k)
        agents = np.asarray(agents, dtype=np.int64)
        na = len(agents)
        me = sa[None, :] == agents[:, None]
        wrong = ~me & ~self.exact[agents[:, None], sa[None, :]]
        # only agents that do not know every other DF exactly can need a correction
        cand = np.flatnonzero(wrong.any(axis=1))
        base = np.zeros(na, dtype=np.int8)
        if cand.size == 0:
            return base, np.zeros(na + 1, dtype=np.int64), np.zeros((0, 5))
        ag, me, wrong = agents[cand], me[cand], wrong[cand]
        kn = self.known[ag[:, None], sa[None, :]] & ~me
        truep, trueh = self.positions[sa], self.headings[sa]
        kr, kc = np.nonzero(kn)
        bel_p = self.tables.pos[ag[kr], sa[kc]]  # believed poses of the known pairs
        bel_h = self.tables.head[ag[kr], sa[kc]]
        rel_bel = np.zeros(kn.shape, dtype=bool)
        if reach is None:
            rel_true = np.broadcast_to(self._touches_need(k, truep, ss)[None, :], kn.shape)
            rel_bel[kr, kc] = self._touches_need(k, bel_p, ss[kc])
        else:
            r = np.asarray(reach, float)[cand]
            p = self.positions[ag]
            lim = (r[:, None] + ss[None, :]) ** 2  # cells within both: triangle inequality
            rel_true = ((truep[None] - p[:, None]) ** 2).sum(-1) <= lim
            rel_bel[kr, kc] = ((bel_p - p[kr]) ** 2).sum(-1) <= lim[kr, kc]
        tp = np.zeros((*kn.shape, 2))
        th = np.zeros(kn.shape)
        tp[kr, kc], th[kr, kc] = bel_p, bel_h
        # base E: + true DF of every other slot not known exactly, − believed DF of stale ones
        e_plus = wrong & rel_true
        e_minus = wrong & kn & rel_bel
        # base D*: − own DF (true pose), − believed DF of every known slot
        d_own = me & rel_true
        d_minus = kn & rel_bel
        n_e = e_plus.sum(1) + e_minus.sum(1)
        n_d = d_own.sum(1) + d_minus.sum(1)
        sub = (n_d < n_e).astype(np.int8)
        base[cand] = sub
        rows = []  # (agent row, footprint, x, y, θ, sign)
        for mask, xy, hh, sign, b in (
            (e_plus, None, None, 1.0, 0),
            (e_minus, tp, th, -1.0, 0),
            (d_own, None, None, -1.0, 1),
            (d_minus, tp, th, -1.0, 1),
        ):
            m = mask & (sub[:, None] == b)
            r, c = np.nonzero(m)
            if r.size == 0:
                continue
            x = truep[c] if xy is None else xy[r, c]
            h = trueh[c] if hh is None else hh[r, c]
            rows.append(np.column_stack([cand[r], sf[c], x, h, np.full(r.size, sign)]))
        if rows:
            allr = np.concatenate(rows)
            allr = allr[np.argsort(allr[:, 0], kind="stable")]
        else:
            allr = np.zeros((0, 6))
        counts = np.bincount(allr[:, 0].astype(np.int64), minlength=na)
        ptr = np.zeros(na + 1, dtype=np.int64)
        np.cumsum(counts, out=ptr[1:])
        return base, ptr, np.ascontiguousarray(allr[:, 1:])

    # -------------------------------------------------------------- the laws' questions
    def local(self, agents: np.ndarray, radius: float = 0.0):
        """As :meth:`FieldState.local`, each agent on its own Ê_i."""
        from ..core import kernels
        from ..core.binding import Local
        from ..core.estimate import local_corrected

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
            kernels.local(grp.footprint.kind, grp.prm, grp.ras,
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
                local_corrected(grp.footprint.kind, grp.prm, grp.ras,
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
        from ..core.estimate import pf_correction

        fs, eng = self.fs, self.engine
        g = eng.grid
        base, ptr, sp = self.splats(k, uniq_agents, None)
        out = np.zeros((len(uniq_agents), 3))
        sig = _sigma(eng.sigma[k])
        bases = (fs.error[k], fs.desired[k])
        for b in (0, 1):
            pick = np.flatnonzero((base == b) & (np.diff(ptr) > 0))
            if pick.size == 0:
                continue
            pp, ss = _subset(ptr, sp, pick)
            o = np.zeros((pick.size, 3))
            pf_correction(np.ascontiguousarray(self.positions[uniq_agents[pick]]), pp, ss,
                          *self._fp_tables, np.ascontiguousarray(bases[b]), fs.error[k],
                          fs.desired[k], sig, g.cell_area, g.origin[0], g.origin[1], g.dx,
                          g.dy, float(gamma_pf), float(gamma_d), o)  # fmt: skip
            out[pick] = o
        return base, out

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


def _cat(parts: list[np.ndarray], dtype) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)


def _sigma(sigma) -> np.ndarray:
    """σ for the kernels: an empty array means σ = 1."""
    return np.empty((0, 0)) if sigma is None else np.ascontiguousarray(sigma, dtype=float)


def _subset(ptr: np.ndarray, rows: np.ndarray, pick: np.ndarray):
    """The CSR list (ptr, rows) restricted to the entries ``pick``."""
    lens = np.diff(ptr)[pick]
    pp = np.zeros(pick.size + 1, dtype=np.int64)
    np.cumsum(lens, out=pp[1:])
    take = np.concatenate([np.arange(ptr[a], ptr[a + 1]) for a in pick])
    return pp, np.ascontiguousarray(rows[take])


def informed(sim: Simulator, state: SimState, fs: FieldState):
    """The fields the laws read at ``state``: ``fs`` itself with global knowledge."""
    comm = sim.communication
    if comm is None or comm.is_global:
        return fs
    tables = state.extra.get(KEY)
    if tables is None:  # a state made elsewhere: what one round at this instant would give
        tables = communicate(comm, state, empty_tables(comm, state.n_agents))
    return InformedFields(fs, tables, state)


def _estimate_error(sim, state, ev) -> np.ndarray:
    view = ev.informed
    return np.zeros(state.n_agents) if view is None else view.estimate_error()


def _tables(state) -> Tables:
    return state.extra[KEY]


PROBES = {
    "estimate_error": _estimate_error,
    "neighbors": lambda sim, state, ev: _tables(state).degree.astype(float),
    "messages": lambda sim, state, ev: float(_tables(state).sent),
    "bytes": lambda sim, state, ev: float(_tables(state).bytes),
    "delivered": lambda sim, state, ev: float(_tables(state).delivered),
    "dropped": lambda sim, state, ev: float(_tables(state).dropped),
    "components": lambda sim, state, ev: float(_tables(state).components),
    "messages_total": lambda sim, state, ev: float(_tables(state).totals[0]),
    "bytes_total": lambda sim, state, ev: float(_tables(state).totals[1]),
    "dropped_total": lambda sim, state, ev: float(_tables(state).totals[3]),
}
