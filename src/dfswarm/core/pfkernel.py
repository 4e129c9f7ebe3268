"""The potential-field kernel of Eq. 15, written once.

    K(o) ρ = γ_PF (o/d) ρ / (γ_D + γ_PF² d²),   d = |o|,  o = q − p,

so an agent's potential-field command is Σ_q K(q − p) ρ_q = Σ_q pf_weight(ρ_q, d²) · o.
:func:`pf_weight` is plain arithmetic: NumPy calls it on arrays (the dense reference, the FFT
kernel tables) and the compiled kernels call the very same function, compiled and inlined
(:mod:`dfswarm.core.kernels`), so every evaluation of Eq. 15 uses one formula. At d = 0 the
kernel is taken as 0 (the cell under the agent pulls it nowhere); callers mask d² = 0.
"""

from __future__ import annotations

import numpy as np


def pf_weight(rho, d2, gamma_pf, gamma_d):
    """γ_PF ρ / (d (γ_D + γ_PF² d²)): multiplied by o = q − p it is K(o) ρ. Scalars or arrays."""
    return gamma_pf * rho / (np.sqrt(d2) * (gamma_d + gamma_pf * gamma_pf * d2))


def taper_weight(t):
    """The near part's share w(t) of the kernel, t = (d − r1)/(r2 − r1) clipped to [0, 1]:
    1 − (10t³ − 15t⁴ + 6t⁵), the C² smoothstep (so the far part K·(1 − w) is smooth enough to
    sample on coarse nodes). Plain arithmetic, like :func:`pf_weight`: a polynomial, unlike a
    cosine taper, lets the compiled near sum run in SIMD lanes."""
    return 1.0 - t * t * t * (10.0 - t * (15.0 - 6.0 * t))


def pf_weight_masked(rho, d2, gamma_pf, gamma_d):
    """:func:`pf_weight` on arrays with 0 where d² = 0."""
    d2 = np.asarray(d2, dtype=float)
    safe = np.where(d2 > 0.0, d2, 1.0)
    return np.where(d2 > 0.0, pf_weight(rho, safe, gamma_pf, gamma_d), 0.0)
