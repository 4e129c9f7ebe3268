"""Collision-free motion: a minimally invasive safety filter on the velocity command.

The filter is a discrete-time control barrier function (CBF) quadratic program, one sparse QP
per step solved with Clarabel (an interior-point conic solver: exact speed cones, accurate
constraints)::

    min Σ_i |u_i − û_i|²   over the commands u of those agents, û the law's (speed-clipped)
    s.t. h(next) ≥ (1 − γ) h(now) for every barrier h, linearised conservatively,
         |u_i| ≤ max_speed_i                                  (second-order cones)

Barriers: h_ij = |p_i − p_j|² − d² for pairs (found with a k-d tree), the distance to each
convex piece of a zone, and the distance to the domain's edges. For a pair, with
r = p_i − p_j and δ = dt (u_i − u_j): |r + δ|² = |r|² + 2 r·δ + |δ|² ≥ |r|² + 2 r·δ, so the
linear constraint 2 r·δ ≥ −γ h_ij guarantees h_ij(next) ≥ (1 − γ) h_ij ≥ 0 at the next
step, exactly (not only in continuous time). Zones use a supporting half-plane of each
convex piece (:mod:`dfswarm.core.zones`), exact for the same reason. Pairs and zones too far
to matter within one step at full speed are left out: their constraints cannot bind.

Which agents the QP moves: if the law's commands keep every barrier, nothing is solved and
the commands pass unchanged. Otherwise the QP is over the agents of the broken barriers, the
others held to their commands (their terms move to the right-hand side); if that is
infeasible (a crowd pressing from behind) or those agents are most of the candidates, over
every agent with a barrier near. Speed of the filter: ``benchmarks/bench_safety.py``.

After the solve the next positions are checked with the exact (quadratic) barriers; an agent
whose step would still break one (solver tolerance, an infeasible jam) is held still, and the
check repeats — holding every agent still keeps every distance, so this always ends safe.

What is guaranteed: for single integrators, separation ≥ min_separation and no zone entered at
every step, provided the initial state is safe (the loader refuses one that is not). For a
double integrator the QP's answer is a velocity it reaches in one step (a cone of radius
max_accel·dt around its velocity), so the step is exact whenever the QP is feasible; the
barriers look one step ahead only, so a vehicle too fast to brake in time makes it infeasible
and is then only slowed as hard as it can (measured on the bundled ``safety`` crowd with
max_accel 2: smallest distance 0.28 for d = 0.5, zones entered). For a unicycle the filter
makes the *desired* velocity safe and the vehicle tracks it within its turn rate, with no
guarantee (same crowd: smallest distance 0.36, zones entered). A braking-distance
(higher-order) barrier would be needed for either; it is not implemented.

Agents the filter holds (speed ≤ 10 % of what the law asks, while the law asks ≥ 0.01) are
counted; ``held_s`` (a probe) is each agent's current stretch of being held, in seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.registry import Registry

if TYPE_CHECKING:
    from .context import Context, Probe, SafetyFilterLike
    from .state import SimState

TOL = 1e-9  # relative slack of the final exact check (solver round-off)
ZONE_MARGIN = 1e-7  # units: the filter keeps agents this far outside a zone's edge


@dataclass(frozen=True)
class SafetyConfig:
    """What the filter keeps: ``min_separation`` between agents (None: no pair constraint),
    ``zones`` (:mod:`dfswarm.core.zones`) no agent enters; ``decay`` γ ∈ (0, 1] (how fast an
    agent may close in on a barrier: h' ≥ (1 − γ) h each step); ``hold_time`` (s): agents
    held at least this long are reported as deadlocked; ``vertical_separation`` (altitude
    missions, None: none): agents that far apart vertically need no horizontal separation
    (:mod:`dfswarm.sim.safety_vertical`)."""

    min_separation: float | None = None
    zones: tuple[Any, ...] = ()
    decay: float = 0.5
    hold_time: float = 5.0
    filter: str = "cbf"  # the registered filter that keeps them (SAFETY_FILTERS)
    vertical_separation: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "zones", tuple(self.zones))
        d = self.min_separation
        if d is not None and not (d > 0 and np.isfinite(d)):
            raise ValueError(f"min_separation must be > 0 (got {d})")
        if not 0 < self.decay <= 1:
            raise ValueError(f"decay must lie in (0, 1] (got {self.decay})")
        h = self.vertical_separation
        if h is not None and not (h > 0 and np.isfinite(h)):
            raise ValueError(f"vertical_separation must be > 0 (got {h})")
        if h is not None and d is None:
            raise ValueError("vertical_separation needs min_separation (the horizontal one)")
        if not self.hold_time > 0:
            raise ValueError(f"hold_time must be > 0 (got {self.hold_time})")
        SAFETY_FILTERS[self.filter]  # "unknown safety filter 'x' (choose one of 'cbf')"


def make_filter(config: SafetyConfig) -> SafetyFilterLike:
    """The registered filter ``config.filter`` for these settings."""
    return SAFETY_FILTERS[config.filter](config)


def min_distance(ctx: Context, state: SimState, ev: Any = None) -> float:
    """The smallest distance between two active agents (inf with fewer than two)."""
    from scipy.spatial import cKDTree

    p = state.positions[state.active]
    if len(p) < 2:
        return float("inf")
    d, _ = cKDTree(p).query(p, k=2)
    return float(d[:, 1].min())


class SafetyFilter:
    """The simulator's ``safety`` hook: ``filter(context, state, u) -> u`` (see module doc).

    It keeps one piece of memory, how long each agent has been held, which starts again
    whenever the state it gets is not the successor of the last one (a reset, a branch)."""

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        self._held = np.zeros(0, dtype=np.int64)
        self._last_step = -2
        self._pairs = np.zeros((0, 2), dtype=np.int64)
        self._skip_small = 0
        self.qp_agents = 0  # agents in the last QP (0: no constraint could bind)
        # altitude missions: the simulator calls safety_vertical.filter_3d (command and climb
        # rate) with this filter instead
        self.vertical = config.vertical_separation is not None

    # ------------------------------------------------------------------ the hook
    @property
    def probes(self) -> Mapping[str, Probe]:
        """What the recorder keeps of the filter: each agent's held time, the smallest gap."""
        return {"safety_held_s": self.held_s, "safety_min_distance": min_distance}

    def __call__(self, sim: Context, state: SimState, u: np.ndarray) -> np.ndarray:
        """The safe commands: the smallest change to ``u`` (n, 2) that keeps every barrier at the
        next step (a QP); ``u`` itself when it already does."""
        act = np.flatnonzero(state.active)
        out = np.array(u, dtype=float)
        if act.size:
            grp = state.group[act]
            vmax = np.array([_max_speed(v) for v in sim.vehicles])[grp]
            # a double integrator's next velocity lies within max_accel·dt of its velocity
            room = np.array([_accel(v) * sim.dt for v in sim.vehicles])[grp]
            vel = np.asarray(state.velocities, float)[act]
            out[act] = self._filter(sim, state.positions[act], out[act], vmax, room, vel)
        self._count_held(state, u, out, act)
        return out

    def _filter(self, sim, p, ud, vmax, room, vel) -> np.ndarray:
        dt, cfg = sim.dt, self.config
        g = cfg.decay
        u0 = _clip_speed(ud, vmax)
        # without a speed limit the QP's answer stays within twice the fastest wish
        cap = np.where(np.isfinite(vmax), vmax, 2.0 * float(np.hypot(*u0.T).max(initial=0.0)))
        m0 = _motion(u0, vel, room, vmax)  # what the vehicles will do with the commands
        reach = np.maximum(cap, np.hypot(*m0.T))
        reach = np.where(np.isfinite(room), np.maximum(reach, np.hypot(*vel.T) + room), reach)
        step = dt * float(reach.max(initial=0.0))  # farthest any agent moves this step
        self.qp_agents = 0
        if step <= 0:
            return u0
        rows = self._constraints(sim, p, step, g, dt)
        if rows is None:
            return u0
        i, j, a, b = rows
        broken = _lhs(a, i, j, m0) < b
        if not broken.any():
            return u0  # every linear barrier holds: the step is exactly safe as it is
        # the QP over the agents of the broken rows, the others fixed at their motion (which
        # keeps every row that touches none of them); if a fixed partner makes that
        # infeasible (a crowd pressing from behind), the QP over every agent in a row
        who = _agents_of(i[broken], j[broken], len(p))
        every = _agents_of(i, j, len(p))
        ok = False
        qp = (u0, m0, cap, room, vel, i, j, a, b)
        # the smaller QP is worth a try unless it covers most agents anyway or failed within
        # the last 10 steps (a crowd that presses now presses at the next steps too)
        self._skip_small = max(self._skip_small - 1, 0)
        if who.sum() < 0.5 * every.sum() and not self._skip_small:
            x, ok = self._solve(*qp, who)
            self._skip_small = 0 if ok else 10
        if not ok:
            who = every
            x, ok = self._solve(*qp, who)
        return self._make_exact(sim, p, x, dt, who, (vel, room, vmax))

    def _constraints(self, sim, p, step, g, dt):
        """Linear rows a·(u_i − u_j) ≥ b (j = −1: a single agent), only those that can bind."""
        from scipy.spatial import cKDTree

        d = self.config.min_separation
        rows: list[tuple[np.ndarray, ...]] = []  # (i, j, a, b) blocks
        self._pairs = np.zeros((0, 2), dtype=np.int64)
        if d is not None and len(p) > 1:
            # the constraint n·(u_i − u_j) ≥ −γ h / (2|r| dt) can bind only if
            # γ (|r|² − d²) ≤ 2 |r| · 2 step, i.e. |r| ≤ c + sqrt(c² + d²), c = 2 step / γ
            c = 2 * step / g
            reach = c + np.sqrt(c * c + d * d)
            pairs = cKDTree(p).query_pairs(reach, output_type="ndarray")
            self._pairs = pairs  # reach >= d + 2 step: every pair the exact check needs
            if len(pairs):
                pi, pj = pairs[:, 0], pairs[:, 1]
                r = p[pi] - p[pj]
                dist = np.hypot(r[:, 0], r[:, 1])
                n = r / np.where(dist > 0, dist, 1.0)[:, None]
                n[dist == 0] = (1.0, 0.0)
                h = dist * dist - d * d
                rows.append((pi, pj, n, -g * h / (2 * np.maximum(dist, 1e-12) * dt)))
        for zone in self.config.zones:
            who = _near_box(zone, p, step / g + ZONE_MARGIN)
            for dist, n in zone.nearest(p[who]):
                gap = dist - ZONE_MARGIN
                near = np.flatnonzero(gap * g <= step)
                if near.size:
                    rows.append((who[near], np.full(near.size, -1), n[near], -g * gap[near] / dt))
        (x0, x1), (y0, y1) = sim.grid.bounds
        for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
            e = np.zeros(2)
            e[axis] = 1.0
            for sign, gap in ((1.0, p[:, axis] - lo), (-1.0, hi - p[:, axis])):
                near = np.flatnonzero(gap <= step)
                if near.size:
                    a = np.tile(sign * e, (near.size, 1))  # stay in the box (γ = 1)
                    rows.append((near, np.full(near.size, -1), a, -np.maximum(gap[near], 0) / dt))
        if not rows:
            return None
        return tuple(np.concatenate(x) for x in zip(*rows, strict=True))

    def _solve(self, u0, m0, cap, room, vel, i, j, a, b, who) -> tuple[np.ndarray, bool]:
        """The QP over the agents ``who`` (bool mask); the others keep their command (and
        move by ``m0``). A double integrator's answer is a velocity it reaches in one step."""
        import clarabel
        from scipy import sparse

        ids = np.flatnonzero(who)
        col = np.full(len(u0), -1)
        col[ids] = np.arange(len(ids))
        m = len(ids)
        self.qp_agents = m
        jj = np.maximum(j, 0)
        free_i, free_j = who[i], (j >= 0) & who[jj]
        keep = free_i | free_j
        i, jj, a, free_i, free_j = i[keep], jj[keep], a[keep], free_i[keep], free_j[keep]
        # a fixed partner's term moves to the right-hand side
        b = b[keep] - np.where(free_i, 0.0, np.einsum("kc,kc->k", a, m0[i]))
        b = b + np.where(free_j | (j[keep] < 0), 0.0, np.einsum("kc,kc->k", a, m0[jj]))
        k = len(b)
        # rows: −a·u_i + a·u_j ≤ −b  (Clarabel: A x + s = b, s ≥ 0)
        ri, rj = np.flatnonzero(free_i), np.flatnonzero(free_j)
        r_lin = np.concatenate([ri, ri, rj, rj])
        c_lin = np.concatenate([2 * col[i[ri]], 2 * col[i[ri]] + 1,
                                2 * col[jj[rj]], 2 * col[jj[rj]] + 1])  # fmt: skip
        v_lin = np.concatenate([-a[ri, 0], -a[ri, 1], a[rj, 0], a[rj, 1]])
        # speed cones: (cap, u_x, u_y) ∈ SOC  ⇔  rows (0, −1, −1) with b = (cap, 0, 0)
        base = k + 3 * np.arange(m)
        r_soc = np.concatenate([base + 1, base + 2])
        c_soc = np.concatenate([2 * np.arange(m), 2 * np.arange(m) + 1])
        # reachable velocities of double integrators: (room, u − v) ∈ SOC
        di = np.flatnonzero(np.isfinite(room[ids]))
        base2 = k + 3 * m + 3 * np.arange(len(di))
        r_di = np.concatenate([base2 + 1, base2 + 2])
        c_di = np.concatenate([2 * di, 2 * di + 1])
        nrow = k + 3 * m + 3 * len(di)
        A = sparse.csc_matrix(
            (
                np.concatenate([v_lin, -np.ones(2 * m), -np.ones(2 * len(di))]),
                (np.concatenate([r_lin, r_soc, r_di]), np.concatenate([c_lin, c_soc, c_di])),
            ),
            shape=(nrow, 2 * m),
        )
        v_di = vel[ids[di]]
        rhs = np.concatenate([
            -b,
            np.column_stack([cap[ids], np.zeros((m, 2))]).ravel(),
            np.column_stack([room[ids[di]], -v_di[:, 0], -v_di[:, 1]]).ravel(),
        ])  # fmt: skip
        P = sparse.identity(2 * m, format="csc")
        q = -u0[ids].ravel()
        cones = [clarabel.NonnegativeConeT(k)] + [clarabel.SecondOrderConeT(3)] * (m + len(di))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # 1e-6 instead of 1e-8: the exact check after the solve absorbs what this leaves
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-6
        sol = clarabel.DefaultSolver(P, q, A, rhs, cones, settings).solve()
        x = np.array(u0)
        ok = str(sol.status) in ("Solved", "AlmostSolved")
        if ok:
            x[ids] = np.asarray(sol.x).reshape(m, 2)
        # the speed cones hold to round-off: clip so the vehicle's own clip changes nothing
        sp = np.hypot(x[:, 0], x[:, 1])
        return x * np.where(sp > cap, cap / np.where(sp > 0, sp, 1.0), 1.0)[:, None], ok

    def _make_exact(self, sim, p, x, dt, changed, dynamics) -> np.ndarray:
        """Hold still every agent whose step breaks an exact barrier; repeat until none does.
        Only agents whose command the QP ``changed`` (mask) can break a zone's or the box's
        barrier: the others' commands kept every linear barrier."""
        d = self.config.min_separation or 0.0  # pairs exist only when it is set
        x = np.array(x)
        pairs = self._pairs  # found by _constraints for this step
        now_h: np.ndarray | None = None
        if len(pairs):
            r0 = p[pairs[:, 0]] - p[pairs[:, 1]]
            now_h = np.minimum(np.einsum("kc,kc->k", r0, r0) - d * d, 0.0)
        # zones: only the agents that could reach one within this step, piece by piece
        vel, room, vmax = dynamics
        reach_z = dt * float(np.hypot(*_motion(x, vel, room, vmax).T).max(initial=0.0))
        reach_z = (
            max(
                reach_z,
                dt
                * float((np.hypot(*vel.T) + np.where(np.isfinite(room), room, 0)).max(initial=0.0)),
            )
            + ZONE_MARGIN
        )
        sub = np.flatnonzero(changed)
        near_z = [sub[_near_box(z, p[sub], reach_z)] for z in self.config.zones]
        now_z = [
            [np.minimum(dist, ZONE_MARGIN) for dist, _ in z.nearest(p[who])]
            for z, who in zip(self.config.zones, near_z, strict=True)
        ]
        for _ in range(len(p) + 1):
            nxt = sim.grid.clip(p + dt * _motion(x, vel, room, vmax))
            bad = np.zeros(len(p), dtype=bool)
            if now_h is not None:
                r = nxt[pairs[:, 0]] - nxt[pairs[:, 1]]
                broke = np.einsum("kc,kc->k", r, r) - d * d < now_h - TOL * d * d
                bad[pairs[broke].ravel()] = True
            for z, who, before in zip(self.config.zones, near_z, now_z, strict=True):
                for (dist, _), b in zip(z.nearest(nxt[who]), before, strict=True):
                    bad[who[dist < b - 1e-3 * ZONE_MARGIN]] = True
            moving = bad & (x != 0).any(axis=1)
            if not moving.any():
                return x
            x[moving] = 0.0
        return x

    # ------------------------------------------------------------------ deadlock report
    def _count_held(self, state, ud, u, act) -> None:
        n = state.n_agents
        if state.step != self._last_step + 1:
            self._held = np.zeros(n, dtype=np.int64)
        if len(self._held) < n:
            self._held = np.concatenate([self._held, np.zeros(n - len(self._held), np.int64)])
        want = np.hypot(ud[:, 0], ud[:, 1])
        got = np.hypot(u[:, 0], u[:, 1])
        held = np.zeros(n, dtype=bool)
        held[act] = (want[act] >= 0.01) & (got[act] <= 0.1 * want[act])
        self._held = np.where(held, self._held + 1, 0)
        self._last_step = state.step

    def held_s(self, sim: Context, state: SimState, ev: Any = None) -> np.ndarray:
        """Per agent: how long (s) the filter has held it still, up to ``state``."""
        h = np.zeros(state.n_agents)
        if state.step == self._last_step + 1:
            m = min(len(self._held), state.n_agents)
            h[:m] = self._held[:m] * sim.dt
        return h


def _lhs(a, i, j, u) -> np.ndarray:
    """a·(u_i − u_j) per row (j = −1: a·u_i)."""
    out = np.einsum("kc,kc->k", a, u[i])
    two = j >= 0
    out[two] -= np.einsum("kc,kc->k", a[two], u[j[two]])
    return out


def _agents_of(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[i] = True
    mask[j[j >= 0]] = True
    return mask


def _near_box(zone, p: np.ndarray, margin: float) -> np.ndarray:
    """Indices of the points within ``margin`` of the zone's box."""
    lo, hi = zone.box
    return np.flatnonzero(((p >= lo - margin) & (p <= hi + margin)).all(axis=1))


def _clip_speed(u: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    sp = np.hypot(u[:, 0], u[:, 1])
    return u * np.where(sp > vmax, vmax / np.where(sp > 0, sp, 1.0), 1.0)[:, None]


def _motion(u, vel, room, vmax) -> np.ndarray:
    """The velocity each agent moves with this step given commands ``u``: the command itself
    (speed-clipped), or for a double integrator what it reaches (as its ``move`` computes)."""
    out = _clip_speed(u, vmax)
    di = np.flatnonzero(np.isfinite(room))
    if di.size:
        dv = u[di] - vel[di]
        need = np.hypot(dv[:, 0], dv[:, 1])
        r = room[di]
        dv *= np.where(need > r, r / np.where(need > 0, need, 1.0), 1.0)[:, None]
        out[di] = _clip_speed(vel[di] + dv, vmax[di])
    return out


def _accel(vehicle) -> float:
    a = getattr(vehicle, "max_accel", None)
    return np.inf if a is None else float(a)


def _max_speed(vehicle) -> float:
    v = getattr(vehicle, "max_speed", None)
    return np.inf if v is None else float(v)


# name -> factory(SafetyConfig) -> filter: what ``[safety] filter = "..."`` names
SAFETY_FILTERS: Registry[Callable[[SafetyConfig], Any]] = Registry("safety filter")
SAFETY_FILTERS.register("cbf", SafetyFilter)


def register_safety_filter(
    name: str, factory: Callable[[SafetyConfig], Any], *, replace: bool = False
) -> None:
    """Let ``[safety] filter = name`` select ``factory(settings)`` (a ``SafetyFilterLike``)."""
    SAFETY_FILTERS.register(name, factory, replace=replace)
