"""Compiled local kernels (Numba): work only inside each agent's support.

Every kernel takes one footprint (``kind``, flat ``prm``, ``ras`` for rasters) and the agents
that carry it, and loops over the cells of each agent's window: O(N·k²) instead of O(N·G).
Gaussians use their separability (e^(−d²/σ²) = e^(−dx²/σ²)·e^(−dy²/σ²)), so the inner loop is
multiplications only. Results match :mod:`dfswarm.reference` (tests compare the two).

Parameter vectors (see ``Footprint.params``):
  gaussian ``[a, σ, R, support]``; disk ``[a, r, edge, support]``;
  raster ``[m, n, cell, support, oriented]``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_JIT)
def _span(c, r, o, h, n):
    """Index range [i0, i1) of cell centres o + i·h within [c − r, c + r]."""
    i0 = max(0, int(math.ceil((c - r - o) / h)))
    i1 = min(n, int(math.floor((c + r - o) / h)) + 1)
    return i0, max(i0, i1)


@nb.njit(**_JIT)
def _raster_at(ras, cell, lu, lv):
    """Bilinear value of a raster (agent at its centre, zero outside) and its gradient."""
    m, n = ras.shape
    a = lu / cell + 0.5 * (m - 1)
    b = lv / cell + 0.5 * (n - 1)
    a0 = int(math.floor(a))
    b0 = int(math.floor(b))
    ta = a - a0
    tb = b - b0
    v00 = ras[a0, b0] if (0 <= a0 < m and 0 <= b0 < n) else 0.0
    v10 = ras[a0 + 1, b0] if (0 <= a0 + 1 < m and 0 <= b0 < n) else 0.0
    v01 = ras[a0, b0 + 1] if (0 <= a0 < m and 0 <= b0 + 1 < n) else 0.0
    v11 = ras[a0 + 1, b0 + 1] if (0 <= a0 + 1 < m and 0 <= b0 + 1 < n) else 0.0
    v = (1 - ta) * (1 - tb) * v00 + ta * (1 - tb) * v10 + (1 - ta) * tb * v01 + ta * tb * v11
    du = ((1 - tb) * (v10 - v00) + tb * (v11 - v01)) / cell
    dv = ((1 - ta) * (v01 - v00) + ta * (v11 - v10)) / cell
    return v, du, dv


@nb.njit(**_JIT)
def _cell(kind, prm, ras, ox, oy, c, s):
    """Value and pose derivatives (∂/∂px, ∂/∂py, ∂/∂θ) of a non-Gaussian DF at offset o."""
    if kind == 1:  # disk with an edge ramp
        a, r, w = prm[0], prm[1], prm[2]
        d = math.sqrt(ox * ox + oy * oy)
        v = a * min(1.0, max(0.0, (r - d) / w + 0.5))
        if abs(d - r) < 0.5 * w and d > 0.0:
            k = a / (w * d)
            return v, k * ox, k * oy, 0.0
        return v, 0.0, 0.0, 0.0
    # raster
    lu = c * ox + s * oy
    lv = -s * ox + c * oy
    v, vu, vv = _raster_at(ras, prm[2], lu, lv)
    dth = (vu * lv - vv * lu) if prm[4] != 0.0 else 0.0
    return v, -(c * vu - s * vv), -(s * vu + c * vv), dth


@nb.njit(**_JIT)
def splat(kind, prm, ras, pos, th, x0, y0, dx, dy, out):
    """out += Σ_agents D_i on the grid (Eq. 4)."""
    nx, ny = out.shape
    supp = prm[3]
    for a in range(pos.shape[0]):
        px, py = pos[a, 0], pos[a, 1]
        i0, i1 = _span(px, supp, x0, dx, nx)
        j0, j1 = _span(py, supp, y0, dy, ny)
        if kind == 0:
            amp, inv = prm[0], 1.0 / (prm[1] * prm[1])
            r2 = prm[2] * prm[2] if prm[2] < supp else supp * supp
            ey = np.empty(j1 - j0)
            for j in range(j0, j1):
                oy = y0 + j * dy - py
                ey[j - j0] = math.exp(-oy * oy * inv)
            for i in range(i0, i1):
                ox = x0 + i * dx - px
                ex = amp * math.exp(-ox * ox * inv)
                for j in range(j0, j1):
                    oy = y0 + j * dy - py
                    if ox * ox + oy * oy < r2:
                        out[i, j] += ex * ey[j - j0]
        else:
            c, s = math.cos(th[a]), math.sin(th[a])
            for i in range(i0, i1):
                ox = x0 + i * dx - px
                for j in range(j0, j1):
                    v, _, _, _ = _cell(kind, prm, ras, ox, y0 + j * dy - py, c, s)
                    out[i, j] += v


@nb.njit(**_JIT)
def local(kind, prm, ras, pos, th, x0, y0, dx, dy, W, E, R, out):
    """Per-agent integrals over its own window, in one pass (area factors applied by caller).

    out[:, 0:2] = Σ ∂D_i/∂p · W      (−∂J/∂p_i when W = f′(E)·σ·ΔA, Eq. 8)
    out[:, 2]   = Σ ∂D_i/∂θ · W
    out[:, 3]   = Σ D_i              (∫_Q D_i / ΔA, the agent's capacity)
    out[:, 4]   = Σ_{|q−p|≤R} (E + D_i)   (C_i^R / ΔA, Eq. 16; only when R > 0)
    """
    nx, ny = W.shape
    supp = prm[3]
    reach = max(supp, R)
    R2 = R * R
    s2 = supp * supp
    for a in range(pos.shape[0]):
        px, py = pos[a, 0], pos[a, 1]
        i0, i1 = _span(px, reach, x0, dx, nx)
        j0, j1 = _span(py, reach, y0, dy, ny)
        gx = gy = gt = cap = con = 0.0
        if kind == 0:
            amp, inv = prm[0], 1.0 / (prm[1] * prm[1])
            r2 = prm[2] * prm[2] if prm[2] < supp else s2
            ey = np.empty(j1 - j0)
            for j in range(j0, j1):
                oy = y0 + j * dy - py
                ey[j - j0] = math.exp(-oy * oy * inv)
            for i in range(i0, i1):
                ox = x0 + i * dx - px
                ex = amp * math.exp(-ox * ox * inv)
                for j in range(j0, j1):
                    oy = y0 + j * dy - py
                    d2 = ox * ox + oy * oy
                    v = ex * ey[j - j0] if d2 < r2 else 0.0
                    if v != 0.0:
                        w = W[i, j] * v
                        gx += w * ox
                        gy += w * oy
                        cap += v
                    if d2 <= R2:
                        con += E[i, j] + v
            k = 2.0 * inv
            gx *= k
            gy *= k
        else:
            c, s = math.cos(th[a]), math.sin(th[a])
            for i in range(i0, i1):
                ox = x0 + i * dx - px
                for j in range(j0, j1):
                    oy = y0 + j * dy - py
                    d2 = ox * ox + oy * oy
                    v = 0.0
                    if d2 <= s2:
                        v, vx, vy, vt = _cell(kind, prm, ras, ox, oy, c, s)
                        w = W[i, j]
                        gx += vx * w
                        gy += vy * w
                        gt += vt * w
                        cap += v
                    if d2 <= R2:
                        con += E[i, j] + v
        out[a, 0] = gx
        out[a, 1] = gy
        out[a, 2] = gt
        out[a, 3] = cap
        out[a, 4] = con


@nb.njit(**_JIT)
def pf_direct(pos, qx, qy, rho, gpf, gd, out):
    """Eq. 15 summed directly: out_i = Σ_q γ_PF (q − p_i)/d · ρ_q / (γ_D + γ_PF² d²)."""
    for a in range(pos.shape[0]):
        px, py = pos[a, 0], pos[a, 1]
        ux = uy = 0.0
        for c in range(qx.shape[0]):
            ox = qx[c] - px
            oy = qy[c] - py
            d2 = ox * ox + oy * oy
            if d2 > 0.0:
                k = gpf * rho[c] / (math.sqrt(d2) * (gd + gpf * gpf * d2))
                ux += k * ox
                uy += k * oy
        out[a, 0] = ux
        out[a, 1] = uy


@nb.njit(**_JIT)
def pf_near(pos, x0, y0, dx, dy, rho, gpf, gd, r1, r2, out):
    """The near part of Eq. 15, K·w(d), summed directly over cells within r2 of each agent.

    w = 1 for d ≤ r1, a cosine taper to 0 at r2. The far part K·(1 − w) is smooth and is
    evaluated for all agents at once by FFT (see :mod:`dfswarm.potential_fft`).
    """
    nx, ny = rho.shape
    for a in range(pos.shape[0]):
        px, py = pos[a, 0], pos[a, 1]
        i0, i1 = _span(px, r2, x0, dx, nx)
        j0, j1 = _span(py, r2, y0, dy, ny)
        ux = uy = 0.0
        for i in range(i0, i1):
            ox = x0 + i * dx - px
            for j in range(j0, j1):
                q = rho[i, j]
                if q <= 0.0:
                    continue
                oy = y0 + j * dy - py
                d2 = ox * ox + oy * oy
                if d2 <= 0.0 or d2 >= r2 * r2:
                    continue
                d = math.sqrt(d2)
                w = 1.0 if d <= r1 else 0.5 * (1.0 + math.cos(math.pi * (d - r1) / (r2 - r1)))
                k = w * gpf * q / (d * (gd + gpf * gpf * d2))
                ux += k * ox
                uy += k * oy
        out[a, 0] = ux
        out[a, 1] = uy


@nb.njit(**_JIT)
def bilinear_sample(F, x0, y0, dx, dy, pos, out):
    """Sample a node field F (nodes −1 … n, i.e. F[i + 1] is cell i) at points, bilinearly."""
    mx, my = F.shape[0], F.shape[1]
    for a in range(pos.shape[0]):
        fx = (pos[a, 0] - x0) / dx + 1.0
        fy = (pos[a, 1] - y0) / dy + 1.0
        i = min(max(int(math.floor(fx)), 0), mx - 2)
        j = min(max(int(math.floor(fy)), 0), my - 2)
        tx = fx - i
        ty = fy - j
        for c in range(F.shape[2]):
            out[a, c] = (
                (1 - tx) * (1 - ty) * F[i, j, c]
                + tx * (1 - ty) * F[i + 1, j, c]
                + (1 - tx) * ty * F[i, j + 1, c]
                + tx * ty * F[i + 1, j + 1, c]
            )
