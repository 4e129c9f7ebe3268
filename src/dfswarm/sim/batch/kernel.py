"""One compiled pass over a batch of missions: ``prange`` over missions, and inside each the
very kernels :class:`dfswarm.Simulator` runs (the Gaussian splat of
:mod:`dfswarm.core.splat`, the error pass of :mod:`dfswarm.core.fieldpass`, the local integrals
of :mod:`dfswarm.core.kernels`, the direct Eq. 15 sum of :mod:`dfswarm.core.pf_kernels`), called
on one mission's arrays at a time. Each mission is one thread's, so its bits do not depend on
the batch size or the thread count.

What is restated here in compiled form (tests/test_batch.py checks each against the single
mission's code, trajectories to 1e-12): the switching / gradient / potential laws' few lines
of arithmetic on those integrals (``sim/laws``), the vehicles' step (``sim/dynamics``: the
single integrator, the unicycle and the double integrator; :func:`move_agent` is also tested
against each model's ``move`` directly), the
agents' spatial order (``core/kernels._order``), ``demand_near`` and the observations
(``envs/observe``).
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np

from ...core.fieldpass import TILE, tile_pass
from ...core.jit import nb
from ...core.kernels import _gauss_lim, _gauss_table, _local_gauss_agent, _span, _width
from ...core.pf_kernels import _pf_sum, gather_positive
from ...core.splat import _splat_gauss_tiles

LAW_GRADIENT, LAW_POTENTIAL, LAW_SWITCHING = 0, 1, 2
MODE_GRADIENT, MODE_POTENTIAL = 0, 1  # the values of sim.laws.base GRADIENT / POTENTIAL
# gains columns
G_ALPHA, G_BETA, G_GPF, G_GD, G_GAMMA, G_R, G_CRUISE, G_TURN, G_AHEAD = range(9)
G_OBS_R, G_OBS_GPF, G_OBS_GD, G_SPEED, G_DT = range(9, 14)
G_VEHICLE, G_MIN_SPEED, G_MAX_TURN, G_HEADING_GAIN, G_ACCEL = range(14, 19)
N_GAINS = 19
# vehicle codes (the G_VEHICLE column): sim.dynamics' three models
VEH_SINGLE, VEH_UNICYCLE, VEH_DOUBLE = 0, 1, 2
# status codes a mission's pass may leave
OK, BAD_COMMAND, BAD_POSITION, BAD_COST = 0, 1, 2, 3
# the columns of the per-agent vector observations (then neighbour_mask, neighbours)
OBS_COLUMNS = {"position": (0, 2), "velocity": (2, 4), "heading": (4, 6), "descent": (6, 8),
               "coverage": (8, 10), "pull": (10, 12), "demand_near": (12, 13)}  # fmt: skip
_FLAGS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}
_NO_MASK = np.zeros((0, 0), np.bool_)
_tile_pass = tile_pass.serial  # the compiled serial pass (this module parallelises over missions)


@nb.njit(**_FLAGS)
def _order(pos, x0, y0, dx, dy, tile):
    """core.kernels._order compiled: strips of ``tile`` cells along x, by y (stable)."""
    n = pos.shape[0]
    key = np.empty(n, np.int64)
    for a in range(n):
        fx = min(max((pos[a, 0] - x0) / dx, -1.0), 1e9)
        fy = min(max((pos[a, 1] - y0) / dy, -1.0), 1e9)
        key[a] = np.int64(fx) // tile * 2_000_000_001 + np.int64(fy)
    return np.argsort(key, kind="mergesort")


@nb.njit(**_FLAGS)
def _demand_near(dstar, xs, ys, px, py, r):
    """sim.laws.switching.demand_near for one point: D* > 0 at a cell centre within r."""
    nx, ny = dstar.shape
    bound = r * (1 + 1e-12)
    b2 = bound * bound
    dx, dy = xs[1] - xs[0] if nx > 1 else 1.0, ys[1] - ys[0] if ny > 1 else 1.0
    i0 = max(0, int(math.floor((px - bound - xs[0]) / dx)))
    i1 = min(nx, int(math.ceil((px + bound - xs[0]) / dx)) + 1)
    j0 = max(0, int(math.floor((py - bound - ys[0]) / dy)))
    j1 = min(ny, int(math.ceil((py + bound - ys[0]) / dy)) + 1)
    for i in range(i0, i1):
        ox = xs[i] - px
        for j in range(j0, j1):
            if dstar[i, j] > 0.0:
                oy = ys[j] - py
                if ox * ox + oy * oy < b2:
                    return True
    return False


@nb.njit(**_FLAGS)
def _wrap(a):
    """np.angle(np.exp(1j * a))."""
    return cmath.phase(cmath.exp(1j * a))


@nb.njit(**_FLAGS)
def move_agent(g, px, py, th, vx, vy, ux, uy, w, bx0, bx1, by0, by1):
    """One agent's step of its vehicle (sim.dynamics' ``move``, compiled, for the model
    ``g[G_VEHICLE]`` with the limits in the gains row ``g``): (x, y, θ, vx, vy) after ``dt``
    under the command (ux, uy) and the law's heading rate w."""
    dt, s = g[G_DT], g[G_SPEED]
    kind = int(g[G_VEHICLE])
    if kind == VEH_UNICYCLE:  # Unicycle.move: heading tracking, forward speed along θ
        c, sn = math.cos(th), math.sin(th)
        norm = math.hypot(ux, uy)
        err = _wrap(math.atan2(uy, ux) - th)
        om = g[G_HEADING_GAIN] * err if norm > 1e-9 else 0.0
        om = min(max(om, -g[G_MAX_TURN]), g[G_MAX_TURN])
        v = min(max(ux * c + uy * sn, g[G_MIN_SPEED]), s)
        nvx, nvy = v * c, v * sn
        qx, qy = px + dt * nvx, py + dt * nvy
        return min(max(qx, bx0), bx1), min(max(qy, by0), by1), th + dt * om, nvx, nvy
    if kind == VEH_DOUBLE:  # DoubleIntegrator.move: bounded acceleration towards u
        dvx, dvy = ux - vx, uy - vy
        need = math.hypot(dvx, dvy)
        room = g[G_ACCEL] * dt
        if need > room:
            f = room / (need if need > 0 else 1.0)
            dvx, dvy = dvx * f, dvy * f
        nvx, nvy = vx + dvx, vy + dvy
        sp = math.hypot(nvx, nvy)
        if sp > s:
            f = s / sp
            nvx, nvy = nvx * f, nvy * f
        qx, qy = px + dt * nvx, py + dt * nvy
        nx_, ny_ = min(max(qx, bx0), bx1), min(max(qy, by0), by1)
        # a step cut short by the domain's edge also stops the motion across it
        return nx_, ny_, th + dt * w, 0.0 if nx_ != qx else nvx, 0.0 if ny_ != qy else nvy
    # SingleIntegrator.move: ṗ = u, |u| clipped to the speed limit
    norm = math.hypot(ux, uy)
    sc = s / norm if norm > s else 1.0
    qx, qy = px + dt * ux * sc, py + dt * uy * sc
    return min(max(qx, bx0), bx1), min(max(qy, by0), by1), th + dt * w, ux * sc, uy * sc


@nb.njit(**_FLAGS)
def _mission(b, law, gains, prm, dstar, cdes, xs, ys, grid, pos, th, vel, cmd, has_cmd, move,
             u_law, turn_law, mode, cost, loc, pull, near, obs_err, obs_des, ovec, status,
             need, blocks, cells, mesh, D, E, W, rho, coarse, dirty):  # fmt: skip
    """Mission ``b``: (if ``move``) one step of its vehicles under the commands, then the
    evaluation of the new poses: fields, J, the law's commands, what the observations need."""
    x0, y0, dx, dy, bx0, bx1, by0, by1, area, power = (
        grid[0], grid[1], grid[2], grid[3], grid[4], grid[5], grid[6], grid[7], grid[8], grid[9]
    )  # fmt: skip
    g = gains[b]
    n = pos.shape[1]
    nx, ny = dstar.shape[1], dstar.shape[2]
    if move:
        for a in range(n):
            ux = cmd[b, a, 0] if has_cmd[b, a] else u_law[b, a, 0]
            uy = cmd[b, a, 1] if has_cmd[b, a] else u_law[b, a, 1]
            w = turn_law[b, a]  # the law's heading rate, also under outside commands
            if not (math.isfinite(ux) and math.isfinite(uy)):
                status[b] = BAD_COMMAND
                return
            px, py, t, vx, vy = move_agent(g, pos[b, a, 0], pos[b, a, 1], th[b, a], vel[b, a, 0],
                                           vel[b, a, 1], ux, uy, w, bx0, bx1, by0, by1)  # fmt: skip
            pos[b, a, 0], pos[b, a, 1], th[b, a], vel[b, a, 0], vel[b, a, 1] = px, py, t, vx, vy
            if not (math.isfinite(px) and math.isfinite(py)):
                status[b] = BAD_POSITION
                return
    p = pos[b]
    pm = prm[b]
    # the tiles this mission's pass computes: those with demand, those under an agent's window
    # (nothing reads E, W or ρ elsewhere: the local integrals stay in the windows, ρ > 0 and
    # E > 0 only where D* > 0). D is 0 but on the windows of the chunk's previous mission.
    ntx, nty = need.shape[1], need.shape[2]
    for ti in range(ntx):
        for tj in range(nty):
            if dirty[ti, tj]:
                D[ti * TILE : (ti + 1) * TILE, tj * TILE : (tj + 1) * TILE] = 0.0
    dirty[:] = False
    reach = max(pm[3], g[G_OBS_R])
    for a in range(n):
        i0, i1 = _span(p[a, 0], reach, x0, dx, nx)
        j0, j1 = _span(p[a, 1], reach, y0, dy, ny)
        if i1 > i0 and j1 > j0:
            dirty[i0 // TILE : (i1 - 1) // TILE + 1, j0 // TILE : (j1 - 1) // TILE + 1] = True
    mask = need[b] | dirty
    # D (Eq. 4): the simulator's splat, agents in its spatial order
    order = _order(p, x0, y0, dx, dy, max(int(2.0 * pm[3] / dx) + 3, 16))
    _splat_gauss_tiles(pm, p, x0, y0, dx, dy, D, order, _NO_MASK, 1)
    # E, W, ρ and J: the simulator's error pass (on a subset of tiles: the same bits there)
    Jt, Pt = np.zeros(ntx * nty), np.zeros(ntx * nty, np.int64)
    _tile_pass(mask, TILE, dstar[b], D, E, np.zeros((0, 0)), power, area, W, rho, Jt, Pt)
    J = 0.0
    npos = 0  # cells with ρ > 0: all on need tiles, which the pass covers
    for t in range(Jt.shape[0]):
        J += Jt[t]
        npos += Pt[t]
    cost[b] = J
    if not math.isfinite(J):
        status[b] = BAD_COST
        return
    # local integrals (Eq. 8, 16) over the larger of the law's and the observation's R
    R = g[G_OBS_R]
    m, mx = _width(reach, dy), _width(reach, dx)
    lim, inv = _gauss_lim(pm)
    Qx, Qy = _gauss_table(dx, inv, mx), _gauss_table(dy, inv, m)
    same = R * R == lim
    oy, oy2, ey, csum = np.empty(m), np.empty(m), np.empty(m), np.empty(m + 1)
    ox_, ex, xsum, eyo = np.empty(mx), np.empty(mx), np.empty(mx + 1), np.empty(m)
    res = np.empty(5)
    # the direct sum's cells: Engine.potential's gather over the need cells (D* > 0)
    qx, qy, q = gather_positive(cells[b, 1 : 1 + cells[b, 0]], rho.reshape(nx * ny), mesh[0],
                                mesh[1], npos)  # fmt: skip
    for a in range(n):
        _local_gauss_agent(0, pm, np.zeros((1, 1)), p[a, 0], p[a, 1], th[b, a], x0, y0, dx, dy,
                           W, E, R, lim, inv, Qx, Qy, same, oy, oy2, ey, csum, ox_, ex, xsum,
                           eyo, res)  # fmt: skip
        loc[b, a, 0], loc[b, a, 1] = 1.0 * res[0], 1.0 * res[1]
        loc[b, a, 2] = 1.0 * res[2]
        loc[b, a, 3], loc[b, a, 4] = res[3] * area, res[4] * area
        pull[b, a, 0], pull[b, a, 1] = _pf_sum(p[a, 0], p[a, 1], qx, qy, q, g[G_OBS_GPF],
                                               g[G_OBS_GD])  # fmt: skip
        near[b, a] = _demand_near(dstar[b], xs, ys, p[a, 0], p[a, 1], R / 2)
    # the law (sim/laws: gradient Eq. 8, potential Eq. 15, switching Eq. 16 with cruise)
    for a in range(n):
        ahead = g[G_AHEAD]
        if law == LAW_GRADIENT:
            pf = False
        elif law == LAW_POTENTIAL:
            pf = True
        else:
            pf = loc[b, a, 4] <= g[G_GAMMA] * loc[b, a, 3]
        if not pf:
            mode[b, a] = MODE_GRADIENT
            u_law[b, a, 0], u_law[b, a, 1] = g[G_ALPHA] * loc[b, a, 0], g[G_ALPHA] * loc[b, a, 1]
            turn_law[b, a] = ahead * loc[b, a, 2]
            continue
        mode[b, a] = MODE_POTENTIAL
        if g[G_GPF] == g[G_OBS_GPF] and g[G_GD] == g[G_OBS_GD]:
            vx, vy = pull[b, a, 0], pull[b, a, 1]
        else:
            vx, vy = _pf_sum(p[a, 0], p[a, 1], qx, qy, q, g[G_GPF], g[G_GD])
        ux, uy = g[G_BETA] * vx, g[G_BETA] * vy
        c = g[G_CRUISE]
        if law == LAW_SWITCHING and c > 0:
            sp = math.hypot(ux, uy)
            if sp > 0 and sp < c:
                free = not (
                    near[b, a]
                    if g[G_R] == R
                    else _demand_near(dstar[b], xs, ys, p[a, 0], p[a, 1], g[G_R] / 2)
                )
                if free:
                    ux, uy = ux * (c / sp), uy * (c / sp)
        u_law[b, a, 0], u_law[b, a, 1] = ux, uy
        sp = math.hypot(ux, uy)
        err = _wrap(math.atan2(uy, ux) - th[b, a])
        turn_law[b, a] = g[G_TURN] * err if sp > 1e-9 else 0.0
    # the coarse error map around each agent (observe.Observer._coarse / _patches)
    _patches(
        E, p, obs_err[b], cdes[b], obs_des[b], int(grid[10]), bx0, by0, dx, dy, coarse, blocks[b]
    )
    _vector_obs(p, th[b], vel[b], loc[b], pull[b], near[b], ovec[b])
    status[b] = OK


@nb.njit(**_FLAGS)
def _vector_obs(p, th, vel, loc, pull, near, out):
    """One mission's per-agent vector observations (float32 row per agent, in the columns of
    :data:`OBS_COLUMNS`): envs.observe's position, velocity, heading, descent, coverage
    (C_i^R, ∫D_i), pull, demand_near, then neighbour_mask (m) and neighbours (m × 2) — the m
    nearest other agents, nearest first (ties: lower index), p_j − p_i."""
    n = p.shape[0]
    m = (out.shape[1] - 13) // 3
    d = np.empty(n)
    for a in range(n):
        r = out[a]
        r[0], r[1], r[2], r[3] = p[a, 0], p[a, 1], vel[a, 0], vel[a, 1]
        r[4], r[5] = math.cos(th[a]), math.sin(th[a])
        r[6], r[7], r[8], r[9] = loc[a, 0], loc[a, 1], loc[a, 4], loc[a, 3]
        r[10], r[11], r[12] = pull[a, 0], pull[a, 1], 1.0 if near[a] else 0.0
        if m == 0:
            continue
        for j in range(n):
            d[j] = math.hypot(p[j, 0] - p[a, 0], p[j, 1] - p[a, 1]) if j != a else np.inf
        order = np.argsort(d, kind="mergesort")
        for t in range(m):
            found = t < n and math.isfinite(d[order[t]])
            r[13 + t] = 1.0 if found else 0.0
            if found:
                j = order[t]
                r[13 + m + 2 * t] = p[j, 0] - p[a, 0]
                r[13 + m + 2 * t + 1] = p[j, 1] - p[a, 1]
            else:
                r[13 + m + 2 * t] = 0.0
                r[13 + m + 2 * t + 1] = 0.0


@nb.njit(**_FLAGS)
def _patches(E, p, out_err, cdes, out_des, c, bx0, by0, dx, dy, coarse, blocks):
    """Per agent the k × k blocks of max(0, E) (block means of c × c cells, zero-padded) and
    of D* (precomputed, padded) around its block."""
    n, k = out_err.shape[0], out_err.shape[1]
    h = k // 2
    cx, cy = cdes.shape[0] - 2 * h, cdes.shape[1] - 2 * h
    _coarse(E, c, cx, cy, h, True, coarse, blocks)
    for a in range(n):
        ix = min(max(int(math.floor((p[a, 0] - bx0) / (c * dx))), 0), cx - 1)
        iy = min(max(int(math.floor((p[a, 1] - by0) / (c * dy))), 0), cy - 1)
        for u in range(k):
            for v in range(k):
                out_err[a, u, v] = coarse[ix + u, iy + v]
                out_des[a, u, v] = cdes[ix + u, iy + v]


@nb.njit(**_FLAGS)
def _coarse(F, c, cx, cy, h, positive, out, blocks):
    """out = block means of F (or of max(0, F)) over c × c cells, padded with h blocks of
    zeros (each block summed row by row, then divided by c², as NumPy's mean does); only the
    blocks ``blocks`` marks (the others are 0)."""
    nx, ny = F.shape
    out[:] = 0.0
    cc = float(c * c)
    for bi in range(cx):
        for bj in range(cy):
            if not blocks[bi, bj]:
                continue
            acc = 0.0
            for i in range(bi * c, min(nx, (bi + 1) * c)):
                for j in range(bj * c, min(ny, (bj + 1) * c)):
                    v = F[i, j]
                    acc += (v if v > 0.0 else 0.0) if positive else v
            out[h + bi, h + bj] = acc / cc
    return out


@nb.njit(parallel=True, **_FLAGS)
def step_batch(which, law, gains, prm, dstar, cdes, xs, ys, grid, pos, th, vel, cmd, has_cmd,
               move, u_law, turn_law, mode, cost, loc, pull, near, obs_err, obs_des, ovec, status,
               need, blocks, cells, mesh, chunks):  # fmt: skip
    """:func:`_mission` for every mission listed in ``which``, in parallel over ``chunks``
    contiguous runs of them (each with its own scratch fields, reused mission to mission)."""
    nx, ny = dstar.shape[1], dstar.shape[2]
    nw = which.shape[0]
    nc = max(1, min(chunks, nw))
    for t in nb.prange(nc):
        D, E = np.zeros((nx, ny)), np.empty((nx, ny))
        W, rho = np.empty((nx, ny)), np.empty((nx, ny))
        dirty = np.zeros((need.shape[1], need.shape[2]), np.bool_)
        coarse = np.empty((cdes.shape[1], cdes.shape[2]))
        for r in range((t * nw) // nc, ((t + 1) * nw) // nc):
            _mission(which[r], law, gains, prm, dstar, cdes, xs, ys, grid, pos, th, vel, cmd,
                     has_cmd, move, u_law, turn_law, mode, cost, loc, pull, near, obs_err,
                     obs_des, ovec, status, need, blocks, cells, mesh, D, E, W, rho, coarse,
                     dirty)  # fmt: skip


@nb.njit(**_FLAGS)
def coarse_desired(dstar, c, cx, cy, h):
    """The padded block means of one mission's D* (static: computed at its reset)."""
    out = np.empty((cx + 2 * h, cy + 2 * h))
    _coarse(dstar, c, cx, cy, h, False, out, np.ones((cx, cy), np.bool_))
    return out


@nb.njit(**_FLAGS)
def demand_tiles(dstar, c, cx, cy, ntx, nty):
    """(tiles, coarse blocks) of one mission's D* holding a cell with D* > 0."""
    tiles = np.zeros((ntx, nty), np.bool_)
    blocks = np.zeros((cx, cy), np.bool_)
    nx, ny = dstar.shape
    for i in range(nx):
        for j in range(ny):
            if dstar[i, j] > 0.0:
                tiles[i // TILE, j // TILE] = True
                blocks[i // c, j // c] = True
    return tiles, blocks
