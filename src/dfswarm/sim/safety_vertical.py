"""Vertical separation: the safety filter of :mod:`dfswarm.sim.safety` in three dimensions.

With ``[safety] vertical_separation = h`` two agents are safe when they are ``min_separation``
(d) apart horizontally **or** h apart vertically: each agent's keep-out volume is a vertical
cylinder of radius d and half-height h around it (the rule of crewed aviation: lateral or
vertical separation). The safe set of a pair is the union of two sets, each with its own
barrier, h_xy = |p_i − p_j|² − d² and h_z = |z_i − z_j| − h; the filter keeps, for each pair
and step, one of them that holds now (≥ 0):

* the one the law's commands already keep (then the pair costs nothing); when both do, the
  vertical one (agents passing above one another are left alone);
* else the one needing the smaller change of command (its row's violation over its normal).

Both barriers' linearisations are exact in discrete time, as in the planar filter: for the
vertical one, with s = sign(z_i − z_j), |Δz + dt Δw| ≥ s (Δz + dt Δw), so the row
s dt (w_i − w_j) ≥ −γ h_z keeps h_z(next) ≥ (1 − γ) h_z ≥ 0, hence the pair is safe at the
next step. The QP is over (u_x, u_y, w) of every agent in a row that can bind::

    min Σ |u_i − û_i|² + (w_i − ŵ_i)²     (horizontal and vertical speeds weigh the same)
    s.t. the chosen rows, the zones' and the domain's rows (horizontal: zones are columns),
         |u_i| ≤ max_speed_i (cones), lo_i ≤ w_i ≤ hi_i

where [lo_i, hi_i] is ±max_climb_rate narrowed so that z + dt w stays in [min_altitude,
max_altitude] (:meth:`dfswarm.sim.altitude.AltitudeLimits.rate_bounds`): the vehicle's
vertical limits hold by construction. Agents of a planar group (no altitude) can only be
separated horizontally. The exact check after the solve holds still (u = 0, w = 0) every agent
whose step leaves a pair neither d apart horizontally nor h apart vertically and less safe
than it was, and repeats: holding everyone still keeps every pair as it was.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .safety import TOL, ZONE_MARGIN, _accel, _max_speed, _motion, _near_box

if TYPE_CHECKING:
    from .context import Context
    from .safety import SafetyFilter
    from .state import SimState


def filter_3d(
    flt: SafetyFilter | Any, sim: Context, state: SimState, u: np.ndarray, climb: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The safe (horizontal command (n, 2), climb rate (n,)): the smallest change keeping
    every pair d apart horizontally or h apart vertically, every zone and the domain at the
    next step; ``bounds`` (lo, hi) (n,) are the climb rates the vehicles allow this step.
    ``flt``: the :class:`dfswarm.sim.safety.SafetyFilter` whose settings and memory it uses."""
    act = np.flatnonzero(state.active)
    out = np.array(u, dtype=float)
    w_out = np.zeros(len(out))
    lo_all, hi_all = bounds
    w_out[act] = np.clip(np.nan_to_num(np.asarray(climb, float)[act]), lo_all[act], hi_all[act])
    if act.size:
        grp = state.group[act]
        vmax = np.array([_max_speed(v) for v in sim.vehicles])[grp]
        room = np.array([_accel(v) * sim.dt for v in sim.vehicles])[grp]
        vel = np.asarray(state.velocities, float)[act]
        z = np.asarray(state.altitudes, float)[act]
        out[act], w_out[act] = _filter(
            flt, sim, state.positions[act], z, out[act], w_out[act],
            (vmax, room, vel, lo_all[act], hi_all[act]),
        )  # fmt: skip
    flt._count_held(state, u, out, act)
    return out, w_out


def _filter(flt, sim, p, z, ud, w0, dyn) -> tuple[np.ndarray, np.ndarray]:
    from .safety import _clip_speed

    vmax, room, vel, lo, hi = dyn
    dt, cfg = sim.dt, flt.config
    g, d, hz = cfg.decay, cfg.min_separation, cfg.vertical_separation
    u0 = _clip_speed(ud, vmax)
    cap = np.where(np.isfinite(vmax), vmax, 2.0 * float(np.hypot(*u0.T).max(initial=0.0)))
    m0 = _motion(u0, vel, room, vmax)
    reach = np.maximum(cap, np.hypot(*m0.T))
    reach = np.where(np.isfinite(room), np.maximum(reach, np.hypot(*vel.T) + room), reach)
    step = dt * float(reach.max(initial=0.0))
    flt.qp_agents = 0
    if step <= 0:
        step = 1e-12  # the climb may still close a vertical gap: look at touching pairs
    rows = flt._constraints(sim, p, step, g, dt)
    if rows is None:
        return u0, w0
    i, j, a2, b = rows
    a = np.column_stack([a2, np.zeros(len(b))])
    npair = len(flt._pairs)
    if npair:  # choose each pair's barrier: horizontal (as built) or vertical
        pi, pj = flt._pairs[:, 0], flt._pairs[:, 1]
        dzp = z[pi] - z[pj]
        h_z = np.where(np.isfinite(dzp), np.abs(dzp) - hz, -np.inf)
        r = p[pi] - p[pj]
        h_xy = np.einsum("kc,kc->k", r, r) - d * d
        s = np.where(dzp >= 0, 1.0, -1.0)
        b_z = -g * np.maximum(h_z, 0.0) / dt
        viol_xy = np.maximum(b[:npair] - _lhs3(a[:npair], pi, pj, m0, w0), 0.0)
        viol_z = np.maximum(b_z - s * (w0[pi] - w0[pj]), 0.0)
        use_z = (h_z >= 0) & ((h_xy < 0) | (viol_z <= viol_xy))
        a[:npair][use_z] = 0.0
        a[:npair, 2][use_z] = s[use_z]
        b[:npair][use_z] = b_z[use_z]
    broken = _lhs3(a, i, j, m0, w0) < b
    if not broken.any():
        return u0, w0
    who = np.zeros(len(p), dtype=bool)
    who[i] = True
    who[j[j >= 0]] = True
    x, w, _ok = _solve(flt, (u0, w0, m0, cap, room, vel, lo, hi), (i, j, a, b), who)
    return _make_exact(flt, sim, p, z, x, w, who, (vel, room, vmax))


def _lhs3(a, i, j, m, w) -> np.ndarray:
    """a·(v_i − v_j) per row (j = −1: a·v_i), v = (motion_x, motion_y, climb)."""
    v = np.column_stack([m, w])
    out = np.einsum("kc,kc->k", a, v[i])
    two = j >= 0
    out[two] -= np.einsum("kc,kc->k", a[two], v[j[two]])
    return out


def _solve(flt, agents, rows, who) -> tuple[np.ndarray, np.ndarray, bool]:
    """The QP over (u_x, u_y, w) of the agents ``who``; the others keep their motion."""
    import clarabel
    from scipy import sparse

    u0, w0, m0, cap, room, vel, lo, hi = agents
    i, j, a, b = rows
    ids = np.flatnonzero(who)
    col = np.full(len(u0), -1)
    col[ids] = np.arange(len(ids))
    m = len(ids)
    flt.qp_agents = m
    v0 = np.column_stack([m0, w0])
    jj = np.maximum(j, 0)
    free_i, free_j = who[i], (j >= 0) & who[jj]
    keep = free_i | free_j
    i, jj, a, free_i, free_j = i[keep], jj[keep], a[keep], free_i[keep], free_j[keep]
    b = b[keep] - np.where(free_i, 0.0, np.einsum("kc,kc->k", a, v0[i]))
    b = b + np.where(free_j | (j[keep] < 0), 0.0, np.einsum("kc,kc->k", a, v0[jj]))
    k = len(b)
    ri, rj = np.flatnonzero(free_i), np.flatnonzero(free_j)
    r_lin = np.concatenate([ri, ri, ri, rj, rj, rj])
    c_lin = np.concatenate([3 * col[i[ri]] + c for c in range(3)]
                           + [3 * col[jj[rj]] + c for c in range(3)])  # fmt: skip
    v_lin = np.concatenate([-a[ri, c] for c in range(3)] + [a[rj, c] for c in range(3)])
    # climb bounds: w ≤ hi, −w ≤ −lo (two nonnegative rows per agent)
    r_box = k + np.arange(2 * m)
    c_box = np.repeat(3 * np.arange(m) + 2, 2)
    v_box = np.tile([1.0, -1.0], m)
    rhs_box = np.column_stack([hi[ids], -lo[ids]]).ravel()
    n_lin = k + 2 * m
    base = n_lin + 3 * np.arange(m)  # speed cones (cap, u_x, u_y)
    r_soc = np.concatenate([base + 1, base + 2])
    c_soc = np.concatenate([3 * np.arange(m), 3 * np.arange(m) + 1])
    di = np.flatnonzero(np.isfinite(room[ids]))  # double integrators: (room, u − v)
    base2 = n_lin + 3 * m + 3 * np.arange(len(di))
    r_di = np.concatenate([base2 + 1, base2 + 2])
    c_di = np.concatenate([3 * di, 3 * di + 1])
    nrow = n_lin + 3 * m + 3 * len(di)
    A = sparse.csc_matrix(
        (
            np.concatenate([v_lin, v_box, -np.ones(2 * m), -np.ones(2 * len(di))]),
            (np.concatenate([r_lin, r_box, r_soc, r_di]),
             np.concatenate([c_lin, c_box, c_soc, c_di])),
        ),
        shape=(nrow, 3 * m),
    )  # fmt: skip
    v_di = vel[ids[di]]
    rhs = np.concatenate([
        -b,
        rhs_box,
        np.column_stack([cap[ids], np.zeros((m, 2))]).ravel(),
        np.column_stack([room[ids[di]], -v_di[:, 0], -v_di[:, 1]]).ravel(),
    ])  # fmt: skip
    P = sparse.identity(3 * m, format="csc")
    q = -np.column_stack([u0[ids], w0[ids]]).ravel()
    cones = [clarabel.NonnegativeConeT(n_lin)] + [clarabel.SecondOrderConeT(3)] * (m + len(di))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-6
    sol = clarabel.DefaultSolver(P, q, A, rhs, cones, settings).solve()
    x, w = np.array(u0), np.array(w0)
    ok = str(sol.status) in ("Solved", "AlmostSolved")
    if ok:
        y = np.asarray(sol.x).reshape(m, 3)
        x[ids], w[ids] = y[:, :2], y[:, 2]
    sp = np.hypot(x[:, 0], x[:, 1])
    x *= np.where(sp > cap, cap / np.where(sp > 0, sp, 1.0), 1.0)[:, None]
    return x, np.clip(w, lo, hi), ok


def _pair_safety(p, z, pairs, d, hz) -> np.ndarray:
    """Per pair: max(h_xy / d², h_z / h), ≥ 0 exactly when the pair is safe."""
    r = p[pairs[:, 0]] - p[pairs[:, 1]]
    sxy = (np.einsum("kc,kc->k", r, r) - d * d) / (d * d)
    dz = np.abs(z[pairs[:, 0]] - z[pairs[:, 1]])
    sz = np.where(np.isfinite(dz), (dz - hz) / hz, -np.inf)
    return np.maximum(sxy, sz)


def _make_exact(flt, sim, p, z, x, w, changed, dynamics) -> tuple[np.ndarray, np.ndarray]:
    """Hold still (u = 0, w = 0) every agent whose step makes a pair unsafe and less safe
    than it was, or brings a changed agent into a zone; repeat until none does."""
    cfg = flt.config
    d, hz, dt = cfg.min_separation, cfg.vertical_separation, sim.dt
    vel, room, vmax = dynamics
    x, w = np.array(x), np.array(w)
    pairs = flt._pairs
    now_s = np.minimum(_pair_safety(p, z, pairs, d, hz), 0.0) if len(pairs) else None
    sub = np.flatnonzero(changed)
    reach = dt * float(
        (np.hypot(*vel.T) + np.where(np.isfinite(room), room, 0) + _cap_of(vmax, x)).max(
            initial=0.0)
    ) + ZONE_MARGIN  # fmt: skip
    near_z = [sub[_near_box(zn, p[sub], reach)] for zn in cfg.zones]
    now_z = [[np.minimum(dist, ZONE_MARGIN) for dist, _ in zn.nearest(p[who])]
             for zn, who in zip(cfg.zones, near_z, strict=True)]  # fmt: skip
    for _ in range(len(p) + 1):
        nxt = sim.grid.clip(p + dt * _motion(x, vel, room, vmax))
        bad = np.zeros(len(p), dtype=bool)
        if now_s is not None:
            broke = _pair_safety(nxt, z + dt * w, pairs, d, hz) < now_s - TOL
            bad[pairs[broke].ravel()] = True
        for zn, who, before in zip(cfg.zones, near_z, now_z, strict=True):
            for (dist, _), b0 in zip(zn.nearest(nxt[who]), before, strict=True):
                bad[who[dist < b0 - 1e-3 * ZONE_MARGIN]] = True
        moving = bad & ((x != 0).any(axis=1) | (w != 0))
        if not moving.any():
            return x, w
        x[moving] = 0.0
        w[moving] = 0.0
    return x, w


def _cap_of(vmax: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Each agent's horizontal speed bound for the zone look-ahead: max_speed, else |x|."""
    return np.where(np.isfinite(vmax), vmax, np.hypot(*x.T))


def check_start(d: float, hz: float, positions: np.ndarray, altitudes: np.ndarray) -> Any:
    """The first pair (i, j) of a start closer than d horizontally and h vertically (None)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(positions).query_pairs(d * (1 - 1e-12), output_type="ndarray")
    if not len(pairs):
        return None
    pairs = pairs[np.lexsort(pairs.T[::-1])]
    dz = np.abs(altitudes[pairs[:, 0]] - altitudes[pairs[:, 1]])
    bad = ~(dz >= hz * (1 - 1e-12))  # NaN (a planar group): only horizontal separation
    return None if not bad.any() else tuple(sorted(pairs[bad][0]))
